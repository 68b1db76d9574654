"""The model learns: a fresh tiny Stage 1 fits one recorded expert episode (`decowam-fit-check`).

The cheap version of the check in `BENCHMARKS.md` (whole episode, 1600 steps, goal 10% of the
mean-action error): the episode's first 48 samples and 500 steps, with a looser goal. The same
run cut to 20 steps must fail it, so the goal separates learning from not learning.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ..lerobot_cli import ENV

REPO_ID = "local/legged_fit"


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=900)


@pytest.fixture(scope="module")
def one_episode(tmp_path_factory) -> Path:
    work = tmp_path_factory.mktemp("fit")
    for args in (
        ("-m", "lerobot_decowam.sim.legged.record", "--raw-root", "raw", "--episodes", "1", "--seed", "100",
         "--variant", "short"),
        ("converters/armdog_to_lerobot.py", "--raw-root", "raw", "--output-root", "data", "--repo-id", REPO_ID,
         "--vcodec", "h264", "--preset", "ultrafast"),
    ):  # fmt: skip
        script = args[0] if args[0] != "-m" else None
        if script is not None:
            args = (str(Path(__file__).parents[2] / script), *args[1:])
        result = _run(*args, cwd=work)
        assert result.returncode == 0, result.stderr[-3000:]
    return work / "data"


def _fit_check(dataset: Path, output: Path, steps: int) -> subprocess.CompletedProcess:
    return _run(
        "-m", "lerobot_decowam.cli.fit_check", "--dataset-root", str(dataset), "--repo-id", REPO_ID,
        "--frames", "48", "--steps", str(steps), "--eval-every", str(max(1, steps // 5)), "--goal", "0.2",
        "--set", "optimizer_lr=3e-4", "--output", str(output), cwd=output.parent,
    )  # fmt: skip


def test_tiny_stage1_fits_one_recorded_episode(one_episode, tmp_path):
    result = _fit_check(one_episode, tmp_path / "fit", steps=500)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    curve = json.loads((tmp_path / "fit" / "fit_check.json").read_text())
    relative = curve["relative_a_mse"]
    assert relative[-1] < 0.2 and relative[0] > 2 * relative[-1], relative
    assert curve["a_roughness"][-1] < curve["a_roughness"][0], curve["a_roughness"]
    assert {"loss", "loss_video", "loss_action"} <= set(curve["losses"])
    assert len(curve["losses"]["loss_action"]) == 500
    assert (tmp_path / "fit" / "fit_check.png").stat().st_size > 10_000


def test_the_goal_is_missed_without_training(one_episode, tmp_path):
    result = _fit_check(one_episode, tmp_path / "short", steps=20)
    assert result.returncode == 1, result.stdout[-2000:] + result.stderr[-2000:]
    assert "failed" in result.stdout
