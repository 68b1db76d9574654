"""A configuration mistake shows its own sentence at the `lerobot-train` and `lerobot-eval` command line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.lerobot_cli import ENV

REPO_ID = "local/toy"

MISTAKES = {
    "--policy.stage=2": "`stage=2` needs `backbone_path`: a Stage-1 checkpoint directory or Hub id",
    "--policy.preset=huge": "`preset` must be one of ['paper', 'small', 'tiny'], got 'huge'.",
    "--policy.base_indices=[6,7,8]": "`arm_indices` and `base_indices` share channels [6]; each channel has one role.",
    "--policy.scheduler_decay_steps=100 --policy.scheduler_warmup_steps=200": "`scheduler_warmup_steps` (200) must",
}


def lerobot(script: str, *args: str, cwd) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", f"lerobot.scripts.{script}", "--policy.type=decowam", *args]
    return subprocess.run(command, capture_output=True, text=True, cwd=cwd, env=ENV, timeout=300)


@pytest.mark.parametrize("mistake", sorted(MISTAKES))
def test_lerobot_train_prints_the_configuration_sentence(mistake, toy_dataset, tmp_path):
    result = lerobot(
        "lerobot_train", *mistake.split(), "--policy.preset=tiny" if "preset" not in mistake else mistake,
        f"--dataset.repo_id={REPO_ID}", f"--dataset.root={toy_dataset}", f"--output_dir={tmp_path / 'out'}",
        cwd=tmp_path,
    )  # fmt: skip
    assert result.returncode != 0
    assert MISTAKES[mistake] in result.stderr, result.stderr[-2000:]
    assert "Couldn't instantiate class" not in result.stderr
    assert not (tmp_path / "out").exists()


def test_lerobot_eval_prints_the_configuration_sentence(tmp_path):
    result = lerobot("lerobot_eval", "--policy.preset=huge", "--env.type=pusht", cwd=tmp_path)
    assert result.returncode != 0
    assert MISTAKES["--policy.preset=huge"] in result.stderr, result.stderr[-2000:]
