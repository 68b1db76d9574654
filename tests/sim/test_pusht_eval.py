"""A DECOWAM checkpoint trained by `lerobot-train` and run by `lerobot-eval` in LeRobot's PushT simulator.

Reloading a saved checkpoint and running it closed-loop guards against silent
checkpoint failures such as images normalized with dataset statistics.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from lerobot_decowam.sim.pusht import record_pusht_dataset

ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}


def _run(args: list[str], cwd) -> str:
    result = subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=900
    )
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout + result.stderr


def test_pusht_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_pusht_dataset(tmp_path / "pusht", episodes=2, steps=60)
    _run(
        [
            "lerobot.scripts.lerobot_train",
            "--dataset.repo_id=local/pusht_scripted",
            f"--dataset.root={dataset}",
            "--dataset.video_backend=pyav",
            "--policy.type=decowam",
            "--policy.preset=tiny",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            "--policy.action_dim=2",
            "--policy.proprio_dim=2",
            "--policy.arm_indices=[0,1]",
            "--policy.base_indices=[]",
            "--policy.n_action_steps=8",
            "--batch_size=2",
            "--num_workers=0",
            "--steps=2",
            "--save_freq=2",
            "--wandb.enable=false",
            f"--output_dir={tmp_path / 'train'}",
        ],
        tmp_path,
    )
    checkpoint = tmp_path / "train" / "checkpoints" / "last" / "pretrained_model"
    preprocessor = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    normalizer = next(s for s in preprocessor["steps"] if "normalizer" in s["registry_name"])
    assert normalizer["config"]["norm_map"]["VISUAL"] == "IDENTITY"
    log = _run(
        [
            "lerobot.scripts.lerobot_eval",
            f"--policy.path={checkpoint}",
            "--env.type=pusht",
            "--env.episode_length=24",
            "--eval.n_episodes=1",
            "--eval.batch_size=1",
            "--policy.device=cpu",
            f"--output_dir={tmp_path / 'eval'}",
        ],
        tmp_path,
    )
    overall = json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]
    assert 0.0 <= overall["pc_success"] <= 100.0 and overall["avg_sum_reward"] >= 0.0, log[-2000:]
    assert list((tmp_path / "eval" / "videos").rglob("*.mp4")), "lerobot-eval rendered no episode video"
