"""Both stages through LeRobot's own `lerobot-train`, then a reload of each checkpoint."""

from __future__ import annotations

import torch

from lerobot_decowam.hashing import file_sha256

from ..lerobot_cli import lerobot_train
from .stage2_checks import check_stage2_run


def test_two_stages_through_lerobot_train_and_reload(toy_dataset, tmp_path):
    stage1, log1 = lerobot_train(toy_dataset, "local/toy", tmp_path / "stage1", steps=4)
    assert "loss_video" in log1 and "loss_action" in log1
    digest = file_sha256(stage1 / "model.safetensors")
    # Checkpoints after steps 2 and 4, so the paths can be compared across training.
    _, log2 = lerobot_train(
        toy_dataset,
        "local/toy",
        tmp_path / "stage2",
        "--policy.stage=2",
        f"--policy.backbone_path={stage1}",
        "--save_freq=2",
        steps=4,
    )
    for term in ("loss_q", "loss_disent", "q_distill", "q_geom", "ba_cross_base"):
        assert term in log2, term
    # Same dataset for both stages: the backbone's statistics, and no shift between the two sets.
    assert "normalizes state and action with the backbone's statistics" in log2
    assert "mean shift up to 0.00 backbone std, std ratio up to 1.00" in log2

    policy = check_stage2_run(stage1, tmp_path / "stage2", digest)
    obs = {
        "observation.images.head": torch.rand(2, 3, 64, 64),
        "observation.state": torch.randn(2, 14),
        "task": ["pick up the box", "pick up the box"],
    }
    assert policy.predict_action_chunk(obs).shape == (2, 48, 14)
