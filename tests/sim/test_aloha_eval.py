"""A DECOWAM checkpoint for a base-less bimanual embodiment, run by `lerobot-eval` in LeRobot's ALOHA simulator."""

from __future__ import annotations

import json

from lerobot_decowam.sim.aloha import record_aloha_dataset

from ..lerobot_cli import lerobot_eval, lerobot_train


def test_aloha_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_aloha_dataset(tmp_path / "aloha", episodes=1, steps=20)
    # No channel-role flags: ALOHA's joint names hold no base velocity, so all 14 channels are the arms'.
    stage1, log = lerobot_train(dataset, "local/aloha_sweep", tmp_path / "stage1")
    assert "loss_action" in log
    assert f"14-D action, 14-D state; arm channels {list(range(14))}, base channels none" in log
    stage2, log = lerobot_train(
        dataset, "local/aloha_sweep", tmp_path / "stage2", "--policy.stage=2",
        f"--policy.backbone_path={stage1}", "--policy.n_action_steps=8",
    )  # fmt: skip
    assert "loss_q" in log and "loss_disent" not in log
    assert "base/arm factorization and ego-motion token are off" in log
    steps = 10
    lerobot_eval(
        stage2, tmp_path / "eval", "--env.type=aloha", "--env.task=AlohaTransferCube-v0",
        f"--env.episode_length={steps}",
    )  # fmt: skip
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall, metrics = info["overall"], info["per_task"][0]["metrics"]
    assert overall["n_episodes"] == 1
    # Ten steps at 50 Hz are 0.2 s: no arm can pick up the cube and hand it over (reward 4, the only success).
    assert metrics["successes"] == [False] and overall["pc_success"] == 0.0
    # The transfer-cube reward is a stage count: 0 untouched, 1 touched, 2 lifted, 3 and 4 the handover.
    (max_reward,), (sum_reward,) = metrics["max_rewards"], metrics["sum_rewards"]
    assert max_reward in (0.0, 1.0, 2.0, 3.0) and sum_reward == int(sum_reward) and sum_reward <= steps * max_reward
    assert len(overall["video_paths"]) == 1 and (tmp_path / overall["video_paths"][0]).stat().st_size > 0
