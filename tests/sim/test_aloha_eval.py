"""A DECOWAM checkpoint for a base-less bimanual embodiment, run by `lerobot-eval` in LeRobot's ALOHA simulator."""

from __future__ import annotations

import json

from lerobot_decowam.sim.aloha import record_aloha_dataset

from ..lerobot_cli import lerobot_eval, lerobot_train

ALOHA_ROLES = ["--policy.arm_indices=[0,1,2,3,4,5,6,7,8,9,10,11,12,13]", "--policy.base_indices=[]"]


def test_aloha_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_aloha_dataset(tmp_path / "aloha", episodes=1, steps=20)
    stage1, log = lerobot_train(dataset, "local/aloha_sweep", tmp_path / "stage1", *ALOHA_ROLES)
    assert "loss_action" in log
    stage2, log = lerobot_train(
        dataset, "local/aloha_sweep", tmp_path / "stage2", *ALOHA_ROLES, "--policy.stage=2",
        f"--policy.backbone_path={stage1}", "--policy.n_action_steps=8",
    )  # fmt: skip
    assert "loss_q" in log and "loss_disent" not in log
    assert "base/arm factorization and ego-motion token are off" in log
    lerobot_eval(
        stage2, tmp_path / "eval", "--env.type=aloha", "--env.task=AlohaTransferCube-v0", "--env.episode_length=10"
    )
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert 0.0 <= overall["pc_success"] <= 100.0
