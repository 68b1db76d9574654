"""The scripted ALOHA expert: joint replays that succeed, failures it must not count, seeding, recording."""

from __future__ import annotations

import gym_aloha  # noqa: F401  (registers the environments)
import gymnasium as gym
import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_decowam.sim import aloha_expert as expert
from lerobot_decowam.sim.aloha import FEATURES, FPS, TASKS
from lerobot_decowam.sim.aloha_waypoints import EPISODE_STEPS

ALOHA_TASKS = ["transfer_cube", "insertion"]
GRIPPERS = [6, 13]  # left, right normalized gripper commands in the (14,) action
SEEDS = {"transfer_cube": [0, 1], "insertion": [0, 6]}  # insertion seed 6 failed with a 9 mm peg lift


def max_replay_reward(task: str, seed: int, actions: np.ndarray) -> float:
    return max(reward for _, reward in expert.replay(task, seed, actions))


@pytest.mark.parametrize("task", ALOHA_TASKS)
def test_expert_replay_succeeds_on_fixed_seeds(task):
    assert expert.expert_success_rate(task, SEEDS[task]) == 1.0


@pytest.mark.parametrize("task", ALOHA_TASKS)
def test_replay_fails_without_grasping_or_moving(task):
    episode = expert.expert_episode(task, 2)
    assert episode.success and episode.actions.shape == (EPISODE_STEPS, 14)
    open_hands = episode.actions.copy()
    open_hands[:, GRIPPERS] = 1.0  # the arms move as scripted but the grippers never close
    assert max_replay_reward(task, 2, open_hands) < expert.MAX_REWARD
    still = np.repeat(episode.actions[:1], EPISODE_STEPS, axis=0)  # hold the start pose
    assert max_replay_reward(task, 2, still) == 0.0


def test_same_seed_same_scene_and_actions():
    first, _ = expert.ee_rollout("transfer_cube", 3)
    again, _ = expert.ee_rollout("transfer_cube", 3)
    other, _ = expert.ee_rollout("transfer_cube", 4)
    assert np.array_equal(first, again)
    assert not np.allclose(first, other)
    for task in ALOHA_TASKS:
        ee = expert.ee_environment(task, 5)
        ee.reset()
        assert np.array_equal(ee.physics.data.qpos[expert.OBJECTS], expert.object_poses(task, 5))
        assert not np.allclose(expert.object_poses(task, 5), expert.object_poses(task, 6))


@pytest.mark.parametrize("task", ALOHA_TASKS)
def test_joint_replay_matches_gym_aloha_env(task):
    """The unrendered replay env steps exactly like `gym.make`'s AlohaEnv (which renders three cameras)."""
    actions = expert.ee_rollout(task, 8)[0][:5]
    env = gym.make(f"gym_aloha/{TASKS[task]}", obs_type="pixels_agent_pos")
    obs, _ = env.reset(seed=8)
    for (mine, reward), action in zip(expert.replay(task, 8, actions), actions, strict=True):
        assert np.array_equal(mine["qpos"], obs["agent_pos"])
        obs, theirs, *_ = env.step(action)
        assert reward == theirs
    env.close()


def test_cli_records_a_loadable_aloha_dataset(tmp_path, capsys):
    frames = 20
    root = tmp_path / "expert"
    expert.main(["--task", "insertion", "--episodes", "1", "--seed", "9", "--root", str(root), "--frames", str(frames)])
    assert "kept 1/1 attempted" in capsys.readouterr().out.splitlines()[-1]
    dataset = LeRobotDataset("local/aloha_expert_insertion", root=root, video_backend="pyav")
    assert dataset.fps == FPS and dataset.num_episodes == 1 and len(dataset) == frames
    for key, spec in FEATURES.items():
        assert dataset.meta.features[key]["dtype"] == spec["dtype"]
        assert tuple(dataset.meta.features[key]["shape"]) == spec["shape"]
    item = dataset[frames - 1]
    assert item["task"] == "insertion"
    assert item["observation.images.top"].shape == (3, 480, 640)
    assert item["observation.images.top"].std() > 0.05  # a rendered scene, not a blank frame
    scripted = expert.expert_episode("insertion", 9).actions[:frames]
    actions = np.stack([dataset[t]["action"].numpy() for t in range(frames)])
    np.testing.assert_array_equal(actions, scripted.astype(np.float32))
    state = np.stack([dataset[t]["observation.state"].numpy() for t in range(frames)])
    replayed = [observation["qpos"] for observation, _ in expert.replay("insertion", 9, scripted)]
    np.testing.assert_array_equal(state, np.stack(replayed).astype(np.float32))  # each state precedes its action
