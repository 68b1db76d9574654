"""Both stages through LeRobot's own `lerobot-train`, then a reload of each checkpoint."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch
from safetensors.torch import load_file

from lerobot_decowam.modeling_decowam import DecowamPolicy


def _train(dataset: Path, output: Path, *extra: str) -> str:
    command = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        "--dataset.repo_id=local/toy",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
        "--policy.type=decowam",
        "--policy.preset=tiny",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=2",
        "--num_workers=0",
        "--steps=4",
        "--save_freq=4",
        "--log_freq=2",
        "--wandb.enable=false",
        f"--output_dir={output}",
        *extra,
    ]
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    result = subprocess.run(command, capture_output=True, text=True, env=env, cwd=output.parent, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout + result.stderr


def test_two_stages_through_lerobot_train_and_reload(toy_dataset, tmp_path):
    log1 = _train(toy_dataset, tmp_path / "stage1")
    assert "loss_video" in log1 and "loss_action" in log1
    stage1 = tmp_path / "stage1" / "checkpoints" / "last" / "pretrained_model"
    log2 = _train(toy_dataset, tmp_path / "stage2", "--policy.stage=2", f"--policy.backbone_path={stage1}")
    for term in ("loss_q", "loss_disent", "q_distill", "q_geom", "ba_cross_base"):
        assert term in log2, term
    stage2 = tmp_path / "stage2" / "checkpoints" / "last" / "pretrained_model"

    policy = DecowamPolicy.from_pretrained(stage2)
    backbone = load_file(str(stage1 / "model.safetensors"))
    state = policy.state_dict()
    assert all(torch.equal(state[k], v) for k, v in backbone.items())
    stored = load_file(str(stage2 / "model.safetensors"))
    assert all(torch.equal(state[k], v) for k, v in stored.items())
    obs = {
        "observation.images.head": torch.rand(2, 3, 64, 64),
        "observation.state": torch.randn(2, 14),
        "task": ["pick up the box", "pick up the box"],
    }
    assert policy.predict_action_chunk(obs).shape == (2, 48, 14)
