"""The full-size benchmark script, run as users first try it: at the `tiny` preset on CPU."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lerobot_decowam.params import parameter_table

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "gpu_suite.py"


def test_gpu_suite_runs_at_tiny_on_cpu_and_writes_every_figure(tmp_path):
    command = [sys.executable, str(SCRIPT), str(tmp_path), "--preset", "tiny", "--device", "cpu", "--dtype", "float32",
               "--repeats", "2", "--batch", "2", "--train-batches", "2", "--sections",
               "inference,stage2_training,stage1_training"]  # fmt: skip
    subprocess.run(command, check=True, capture_output=True, text=True)
    results = json.loads((tmp_path / "results.json").read_text())
    sections = results["sections"]
    assert list(sections) == ["inference", "stage2_training", "stage1_training"]
    assert all("error" not in body["result"] for body in sections.values()), sections
    inference = sections["inference"]["result"]
    assert set(inference["latency_ms"]) == {"fastwam", "decowam"} and min(inference["latency_ms"].values()) > 0
    assert inference["batch2_throughput_over_loop"] > 0
    stage2, stage1 = sections["stage2_training"]["result"], sections["stage1_training"]["result"]
    assert stage2["batch"] == stage1["batch"] == 2 and stage2["step_s"] > 0
    # Stage 2 trains the four paths alone, Stage 1 FastWAM's trainable backbone: the parameter table's counts.
    table = parameter_table("tiny")
    assert stage2["trainable_m"] == pytest.approx(table["decowam_trainable_m"], abs=1e-6)
    assert stage1["trainable_m"] == pytest.approx(table["fastwam_trainable_m"], abs=1e-6)
    assert "## inference" in (tmp_path / "results.md").read_text()
