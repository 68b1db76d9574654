"""The parameter table at the paper's configuration, built on the meta device."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from lerobot_decowam.params import parameter_table


def test_paper_parameter_table_reproduces_the_paper():
    table = parameter_table("paper")
    assert table["fastwam_total_m"] == pytest.approx(6725.44, abs=0.005)
    assert table["fastwam_trainable_m"] == pytest.approx(6020.75, abs=0.005)
    assert table["decowam_total_m"] == pytest.approx(6751.38, rel=0.005)
    assert table["decowam_trainable_m"] == pytest.approx(25.95, rel=0.01)
    assert table["path_adapters_m"] == pytest.approx(30 * (2 * 3072 + 3072 * 128 + 128 + 128 * 3072 + 3072 + 1) / 1e6)
    assert table["path_ego_m"] == pytest.approx((3 * 3072 + 3072) / 1e6)


def test_ablation_switches_change_the_trainable_footprint():
    full = parameter_table("paper")
    no_future = parameter_table("paper", use_future_bottleneck=False)
    assert "path_future_m" not in no_future
    assert no_future["decowam_trainable_m"] == pytest.approx(full["decowam_trainable_m"] - full["path_future_m"])
    assert no_future["fastwam_total_m"] == full["fastwam_total_m"]


def test_console_script_prints_json_with_the_documented_keys():
    out = subprocess.run(
        [sys.executable, "-m", "lerobot_decowam.cli.params", "--preset", "paper", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    table = json.loads(out.stdout)
    for key in ("fastwam_total_m", "fastwam_trainable_m", "decowam_total_m", "decowam_trainable_m"):
        assert key in table
    assert round(table["fastwam_total_m"], 2) == 6725.44
