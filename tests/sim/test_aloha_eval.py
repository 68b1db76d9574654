"""A DECOWAM checkpoint for a base-less bimanual embodiment, run by `lerobot-eval` in LeRobot's ALOHA simulator."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from lerobot_decowam.sim.aloha import record_aloha_dataset

ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}


def _run(args: list[str], cwd) -> str:
    result = subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=900
    )
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout + result.stderr


def test_aloha_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_aloha_dataset(tmp_path / "aloha", episodes=1, steps=20)
    log = _run(
        [
            "lerobot.scripts.lerobot_train",
            "--dataset.repo_id=local/aloha_sweep",
            f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav",
            "--policy.type=decowam",
            "--policy.preset=tiny",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.arm_indices=[0,1,2,3,4,5,6,7,8,9,10,11,12,13]",
            "--policy.base_indices=[]",
            "--policy.stage=1",
            "--policy.n_action_steps=8",
            "--batch_size=2",
            "--num_workers=0",
            "--steps=2",
            "--save_freq=2",
            "--log_freq=1",
            "--wandb.enable=false",
            f"--output_dir={tmp_path / 'stage1'}",
        ],
        tmp_path,
    )
    assert "loss_action" in log
    stage1 = tmp_path / "stage1" / "checkpoints" / "last" / "pretrained_model"
    log = _run(
        [
            "lerobot.scripts.lerobot_train",
            "--dataset.repo_id=local/aloha_sweep",
            f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav",
            "--policy.type=decowam",
            "--policy.preset=tiny",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.arm_indices=[0,1,2,3,4,5,6,7,8,9,10,11,12,13]",
            "--policy.base_indices=[]",
            "--policy.stage=2",
            f"--policy.backbone_path={stage1}",
            "--policy.n_action_steps=8",
            "--batch_size=2",
            "--num_workers=0",
            "--steps=2",
            "--save_freq=2",
            "--log_freq=1",
            "--wandb.enable=false",
            f"--output_dir={tmp_path / 'stage2'}",
        ],
        tmp_path,
    )
    assert "loss_q" in log and "loss_disent" not in log
    assert "base/arm factorization and ego-motion token are off" in log
    checkpoint = tmp_path / "stage2" / "checkpoints" / "last" / "pretrained_model"
    _run(
        [
            "lerobot.scripts.lerobot_eval",
            f"--policy.path={checkpoint}",
            "--env.type=aloha",
            "--env.task=AlohaTransferCube-v0",
            "--env.episode_length=10",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        tmp_path,
    )
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert 0.0 <= overall["pc_success"] <= 100.0
