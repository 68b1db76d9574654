"""Record a small PushT dataset locally (no Hub download) with a scripted pusher.

The pusher drives the agent to a point behind the T block, then through it, with
a little noise. The dataset's keys match `lerobot-eval --env.type=pusht`:
`observation.image` (96x96), `observation.state` (agent x, y) and `action` (target x, y).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .recording import record_rollouts

FPS = 10
TASK = "push the T onto the target"


def _scripted_action(env, rng: np.random.Generator, step: int) -> np.ndarray:
    sim = env.unwrapped
    block = np.asarray(sim.block.position, dtype=np.float64)
    goal = np.asarray(sim.goal_pose[:2], dtype=np.float64)
    direction = (goal - block) / (np.linalg.norm(goal - block) + 1e-6)
    behind = block - 40.0 * direction
    agent = np.asarray(sim.agent.position, dtype=np.float64)
    target = behind if np.linalg.norm(agent - behind) > 15.0 and step % 40 < 25 else block + 20.0 * direction
    return np.clip(target + rng.normal(0.0, 5.0, size=2), 0.0, 512.0).astype(np.float32)


def record_pusht_dataset(
    root: str | Path, episodes: int = 2, steps: int = 60, seed: int = 0, repo_id: str = "local/pusht_scripted"
) -> Path:
    """Write `episodes` scripted PushT episodes of `steps` steps to a LeRobotDataset at `root`."""
    import gym_pusht  # noqa: F401  (registers the environment)
    import gymnasium as gym

    features = {
        "observation.image": {"dtype": "video", "shape": (96, 96, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": ["agent_x", "agent_y"]},
        "action": {"dtype": "float32", "shape": (2,), "names": ["target_x", "target_y"]},
    }
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=features, root=root, robot_type="pusht")
    env = gym.make("gym_pusht/PushT-v0", obs_type="pixels_agent_pos", render_mode="rgb_array")
    rng = np.random.default_rng(seed)
    return record_rollouts(
        env,
        dataset,
        episodes,
        steps,
        seed,
        act=lambda obs, episode, step: _scripted_action(env, rng, step),
        frame=lambda obs: {
            "observation.image": obs["pixels"],
            "observation.state": obs["agent_pos"].astype(np.float32),
        },
        task=TASK,
    )
