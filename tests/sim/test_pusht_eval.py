"""A DECOWAM checkpoint trained by `lerobot-train` and run by `lerobot-eval` in LeRobot's PushT simulator.

Reloading a saved checkpoint and running it closed-loop guards against silent
checkpoint failures such as images normalized with dataset statistics.
"""

from __future__ import annotations

import json

from lerobot_decowam.sim.pusht import record_pusht_dataset

from ..lerobot_cli import lerobot_eval, lerobot_train

PUSHT_ROLES = [
    "--policy.action_dim=2",
    "--policy.proprio_dim=2",
    "--policy.arm_indices=[0,1]",
    "--policy.base_indices=[]",
]


def test_pusht_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_pusht_dataset(tmp_path / "pusht", episodes=2, steps=60)
    checkpoint, _ = lerobot_train(
        dataset, "local/pusht_scripted", tmp_path / "train", *PUSHT_ROLES, "--policy.n_action_steps=8"
    )
    preprocessor = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    normalizer = next(s for s in preprocessor["steps"] if "normalizer" in s["registry_name"])
    assert normalizer["config"]["norm_map"]["VISUAL"] == "IDENTITY"
    log = lerobot_eval(checkpoint, tmp_path / "eval", "--env.type=pusht", "--env.episode_length=24")
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert 0.0 <= overall["pc_success"] <= 100.0 and overall["avg_sum_reward"] >= 0.0, log[-2000:]
    assert list((tmp_path / "eval" / "videos").rglob("*.mp4")), "lerobot-eval rendered no episode video"
