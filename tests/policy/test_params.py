"""The parameter table at the paper's configuration, built on the meta device."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from lerobot_decowam.configuration_decowam import DecowamConfig
from lerobot_decowam.params import parameter_table

PATHS = ("adapters", "future", "base_arm", "ego")


def _mlp(d_in: int, hidden: int, d_out: int) -> int:
    return d_in * hidden + hidden + hidden * d_out + d_out


def test_paper_parameter_table_reproduces_the_paper():
    table = parameter_table("paper")
    # Each figure to the paper's two decimals; the smallest path (ego-motion, 0.012M) exceeds the slack.
    assert table["fastwam_total_m"] == pytest.approx(6725.44, abs=0.005)
    assert table["fastwam_trainable_m"] == pytest.approx(6020.75, abs=0.005)
    assert table["decowam_trainable_m"] == pytest.approx(25.95, abs=0.005)
    assert table["decowam_trainable_m"] == pytest.approx(sum(table[f"path_{name}_m"] for name in PATHS), abs=1e-9)
    assert table["decowam_total_m"] == pytest.approx(table["fastwam_total_m"] + table["decowam_trainable_m"], abs=1e-9)


def test_paper_total_is_reproduced_to_the_printed_digits():
    # The paper prints 6725.44M (FastWAM), 25.95M (trainable) and 6751.38M (DECOWAM): with FastWAM's
    # exact 6725.438M, all three hold only if the four paths together hold 25.945M to 25.947M.
    assert parameter_table("paper")["decowam_total_m"] == pytest.approx(6751.38, abs=0.005)


def test_paper_paths_are_built_from_the_parts_the_paper_describes():
    """Each path's count from its parts: 30 video blocks of width 3072, an action context of width 1024,
    48 VAE channels, a 14-D state, K=48 x 14 actions, d_q=64, 16-D factors, 128-D adapters (the MLPs'
    hidden widths are the configuration's)."""
    table = parameter_table("paper")
    config = DecowamConfig(preset="paper", stage=2, backbone_embedded=True, device="cpu")
    video, action, channels, state, chunk = 3072, 1024, 48, 14, 48 * 14
    adapter = 2 * video + _mlp(video, 128, video) + 1
    assert table["path_adapters_m"] == pytest.approx(30 * adapter / 1e6, abs=1e-9)
    hidden = config.future_hidden_dim
    future = (
        _mlp(2 * channels + state, hidden, 64)  # student q_s([c, s0])
        + _mlp(4 * channels + state, hidden, 64)  # teacher q_t([c, f, s0])
        + 2 * _mlp(64, hidden, chunk)  # the two reconstruction heads
        + 64 * action
        + action  # B_q
    )
    assert table["path_future_m"] == pytest.approx(future / 1e6, abs=1e-9)
    hidden, head = config.factor_hidden_dim, config.factor_head_hidden_dim
    base_arm = (
        2 * _mlp(action, hidden, 16)  # b and m on the pooled action context
        + 32 * action
        + action  # B_ba
        + 2 * _mlp(16, head, 48 * 3)  # base head and reversed base head
        + 2 * _mlp(16, head, 48 * 7)  # arm head and reversed arm head
    )
    assert table["path_base_arm_m"] == pytest.approx(base_arm / 1e6, abs=1e-9)
    assert table["path_ego_m"] == pytest.approx((3 * video + video) / 1e6, abs=1e-9)


def test_ablation_switches_change_the_trainable_footprint():
    full = parameter_table("paper")
    flags = {"adapters": "use_adapters", "future": "use_future_bottleneck", "base_arm": "use_base_arm"}
    for name in PATHS:
        off = parameter_table("paper", **{flags.get(name, "use_ego_motion"): False})
        assert f"path_{name}_m" not in off and all(f"path_{other}_m" in off for other in PATHS if other != name)
        assert off["decowam_trainable_m"] == pytest.approx(full["decowam_trainable_m"] - full[f"path_{name}_m"])
        assert off["fastwam_total_m"] == full["fastwam_total_m"]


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
