"""The PushT planning expert: it succeeds, its actions alone do it, its state copy is exact, its recording."""

from __future__ import annotations

import gym_pusht  # noqa: F401  (registers gym_pusht/PushT-v0)
import gymnasium as gym
import numpy as np
import shapely.geometry as sg
from gym_pusht.envs.pusht import PushTEnv
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_decowam.sim import pusht_expert as expert
from lerobot_decowam.sim.pusht import FEATURES, record_expert_dataset

SEEDS = [2, 3]  # about 110 steps each


def test_expert_succeeds_on_fixed_seeds_where_standing_still_does_not():
    assert expert.expert_success_rate(SEEDS) == 1.0
    env = PushTEnv(obs_type="state")
    for seed in SEEDS:
        observation, _ = env.reset(seed=seed)
        for _ in range(expert.EPISODE_STEPS):
            _, _, success, _, _ = env.step(observation[:2])
            assert not success


def test_recorded_actions_alone_reach_success_at_their_last_step():
    """Replayed open loop in `gym.make`'s env from the same seed, the actions succeed where the episode ended."""
    episode = expert.expert_episode(SEEDS[0])
    env = gym.make("gym_pusht/PushT-v0", obs_type="state")
    env.reset(seed=SEEDS[0])
    successes = [env.step(action)[2] for action in episode.actions]
    assert episode.success and successes[-1] and not any(successes[:-1])
    assert episode.coverage > 0.95


def test_body_state_copy_steps_exactly_like_the_original():
    original, copy = PushTEnv(obs_type="state"), PushTEnv(obs_type="state")
    original.reset(seed=4)
    copy.reset(seed=9)
    block = np.array(original.block.position)
    for _ in range(15):  # push the T so that it moves and turns
        original.step(block)
    expert.BodyState.of(original).apply(copy)
    assert expert.outline_error(copy) == expert.outline_error(original)
    for target in ([100.0, 100.0], [300.0, 200.0], list(block)):
        first, second = original.step(np.array(target))[0], copy.step(np.array(target))[0]
        np.testing.assert_allclose(first, second, atol=1e-6)


def test_outline_error_is_zero_on_the_goal_and_normals_point_out():
    env = PushTEnv(obs_type="state")
    env.reset(seed=0)
    x, y, angle = env.goal_pose
    env.block.angle = angle
    env.block.position = (x, y)
    assert expert.outline_error(env) < 1e-9
    env.block.position = (x + 10.0, y)
    assert abs(expert.outline_error(env) - 10.0) < 1e-9
    outline = sg.Polygon(expert.OUTLINE)
    for point, normal in zip(expert.CONTACTS, expert.NORMALS, strict=True):
        assert outline.distance(sg.Point(point)) < 1e-9
        assert not outline.contains(sg.Point(point + normal)) and outline.contains(sg.Point(point - normal))


def test_recording_keeps_the_successful_episode_with_the_env_features(tmp_path):
    recording = record_expert_dataset(tmp_path / "pusht", episodes=1, seed=SEEDS[0])
    assert (recording.kept, recording.attempted) == (1, 1)
    dataset = LeRobotDataset("local/pusht_expert", root=recording.root)
    for key, feature in FEATURES.items():
        assert dataset.meta.features[key]["shape"] == feature["shape"]
    actions = expert.expert_episode(SEEDS[0]).actions
    recorded = np.stack([dataset.hf_dataset[i]["action"].numpy() for i in range(len(dataset))])
    np.testing.assert_allclose(recorded, actions)
    first = dataset[0]
    assert first["observation.image"].shape == (3, 96, 96) and first["task"] == "push the T onto the target"
