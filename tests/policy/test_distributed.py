"""LeRobot's distributed path (`accelerate launch` of `lerobot-train`) for both stages, as two CPU processes."""

from __future__ import annotations

from lerobot_decowam.hashing import file_sha256

from ..lerobot_cli import accelerate_train
from .stage2_checks import check_stage2_run


def test_both_stages_train_on_two_processes(toy_dataset, tmp_path):
    stage1, log1 = accelerate_train(toy_dataset, "local/toy", tmp_path / "stage1", 29611, steps=3)
    assert "Effective batch size: 2 x 2 = 4" in log1
    digest = file_sha256(stage1 / "model.safetensors")
    _, log2 = accelerate_train(
        toy_dataset,
        "local/toy",
        tmp_path / "stage2",
        29612,
        "--policy.stage=2",
        f"--policy.backbone_path={stage1}",
        "--save_freq=2",
        steps=3,
    )
    assert "Effective batch size: 2 x 2 = 4" in log2 and "loss_q" in log2
    check_stage2_run(stage1, tmp_path / "stage2", digest)
