"""A DECOWAM checkpoint trained by `lerobot-train` and run by `lerobot-eval` in LeRobot's PushT simulator.

Reloading a saved checkpoint and running it closed-loop guards against silent
checkpoint failures such as images normalized with dataset statistics.
"""

from __future__ import annotations

import json

import pytest

from lerobot_decowam.sim.pusht import record_pusht_dataset

from ..lerobot_cli import lerobot_eval, lerobot_train
from .scripted import scripted_eval


def test_pusht_checkpoint_runs_in_lerobot_eval(tmp_path):
    dataset = record_pusht_dataset(tmp_path / "pusht", episodes=2, steps=60)
    # No dimension flags: the widths and channel roles come from the dataset.
    checkpoint, log = lerobot_train(dataset, "local/pusht_scripted", tmp_path / "train", "--policy.n_action_steps=8")
    assert "DECOWAM interface: 2-D action, 2-D state; arm channels [0, 1], base channels none" in log
    config = json.loads((checkpoint / "config.json").read_text())
    assert (config["action_dim"], config["proprio_dim"], config["base_indices"]) == (2, 2, [])
    preprocessor = json.loads((checkpoint / "policy_preprocessor.json").read_text())
    normalizer = next(s for s in preprocessor["steps"] if "normalizer" in s["registry_name"])
    assert normalizer["config"]["norm_map"]["VISUAL"] == "IDENTITY"
    steps = 24
    log = lerobot_eval(checkpoint, tmp_path / "eval", "--env.type=pusht", f"--env.episode_length={steps}")
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall, metrics = info["overall"], info["per_task"][0]["metrics"]
    assert overall["n_episodes"] == 1, log[-2000:]
    # PushT's reward is the T's goal coverage over the success threshold, clipped to 1: at most 1 per step,
    # and 1 whenever the episode succeeds.
    (max_reward,), (sum_reward,), (success,) = metrics["max_rewards"], metrics["sum_rewards"], metrics["successes"]
    assert 0.0 <= max_reward <= 1.0 and max_reward <= sum_reward <= steps * max_reward + 1e-6, log[-2000:]
    assert max_reward == 1.0 or not success
    assert overall["pc_success"] == 100.0 * success and overall["avg_sum_reward"] == pytest.approx(sum_reward)
    assert list((tmp_path / "eval" / "videos").rglob("*.mp4")), "lerobot-eval rendered no episode video"


def initial_reward(seed: int) -> float:
    """PushT's reward for seed `seed` while the agent stays where it starts, from the env itself."""
    import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)
    import gymnasium as gym

    env = gym.make("gym_pusht/PushT-v0", obs_type="pixels_agent_pos")
    try:
        observation, _ = env.reset(seed=seed)
        _, reward, _, _, info = env.step(observation["agent_pos"])
        assert not info["is_success"]
        return float(reward)
    finally:
        env.close()


def test_a_held_agent_scores_the_initial_coverage_of_each_seed_in_lerobot_eval(tmp_path):
    """A policy holding the agent where it starts never moves the T, so every step's reward in `lerobot-eval`
    is the coverage the env gives that seed's layout, and nothing succeeds."""
    steps = 5
    # Two seeds whose T starts partly on the goal, with different coverages: the rewards identify the layouts.
    seed = next(s for s in range(1000, 1100) if 0 < initial_reward(s) != initial_reward(s + 1) > 0)
    expected = [initial_reward(seed), initial_reward(seed + 1)]
    info = scripted_eval(
        tmp_path / "eval", "--env.type=pusht", f"--env.episode_length={steps}", f"--seed={seed}", episodes=2
    )
    metrics = info["per_task"][0]["metrics"]
    assert metrics["successes"] == [False, False] and info["overall"]["pc_success"] == 0.0
    assert metrics["max_rewards"] == pytest.approx(expected, abs=1e-6)
    assert metrics["sum_rewards"] == pytest.approx([steps * r for r in expected], abs=1e-5)
