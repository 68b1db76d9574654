"""LeRobot's distributed path (`accelerate launch` of `lerobot-train`) for both stages, as two CPU processes."""

from __future__ import annotations

import torch
from safetensors.torch import load_file

from lerobot_decowam.modeling_decowam import DecowamPolicy

from ..lerobot_cli import accelerate_train


def test_both_stages_train_on_two_processes(toy_dataset, tmp_path):
    stage1, log1 = accelerate_train(toy_dataset, "local/toy", tmp_path / "stage1", 29611, steps=3)
    assert "Effective batch size: 2 x 2 = 4" in log1
    stage2, log2 = accelerate_train(
        toy_dataset,
        "local/toy",
        tmp_path / "stage2",
        29612,
        "--policy.stage=2",
        f"--policy.backbone_path={stage1}",
        steps=3,
    )
    assert "Effective batch size: 2 x 2 = 4" in log2 and "loss_q" in log2
    state = DecowamPolicy.from_pretrained(stage2).state_dict()
    assert all(torch.equal(state[k], v) for k, v in load_file(str(stage1 / "model.safetensors")).items())
