"""Record a PushT dataset locally (no Hub download): a noisy scripted pusher, or the planning expert.

The scripted pusher drives the agent to a point behind the T block, then through it, with
a little noise: enough to run LeRobot's loops, it rarely succeeds. `record_expert_dataset`
records the episodes of `pusht_expert`'s planner that succeed. The dataset's keys match
`lerobot-eval --env.type=pusht`: `observation.image` (96x96), `observation.state` (agent x, y)
and `action` (target x, y).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .recording import Recording, record_rollouts, record_successes

FPS = 10
TASK = "push the T onto the target"
FEATURES = {
    "observation.image": {"dtype": "video", "shape": (96, 96, 3), "names": ["height", "width", "channels"]},
    "observation.state": {"dtype": "float32", "shape": (2,), "names": ["agent_x", "agent_y"]},
    "action": {"dtype": "float32", "shape": (2,), "names": ["target_x", "target_y"]},
}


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

    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=FEATURES, root=root, robot_type="pusht")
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


def record_expert_dataset(
    root: str | Path,
    episodes: int = 1,
    seed: int = 0,
    repo_id: str = "local/pusht_expert",
    max_attempts: int | None = None,
    progress: bool = False,
) -> Recording:
    """Write `episodes` successful expert episodes to a LeRobotDataset at `root`.

    Seeds `seed`, `seed + 1`, ... are tried in order, at most `max_attempts` (default `2 * episodes`).
    An episode ends at the step the env reports success, as in `lerobot-eval`, and is dropped if it
    does not succeed within the env's 300 steps.
    """
    import gym_pusht  # noqa: F401  (registers the environment)
    import gymnasium as gym

    from .pusht_expert import expert_episode

    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=FEATURES, root=root, robot_type="pusht")
    env = gym.make("gym_pusht/PushT-v0", obs_type="pixels_agent_pos", render_mode="rgb_array")

    def record(obs, action: np.ndarray) -> None:
        state = obs["agent_pos"].astype(np.float32)
        dataset.add_frame(
            {"observation.image": obs["pixels"], "observation.state": state, "action": action, "task": TASK}
        )

    try:
        return record_successes(
            dataset,
            episodes,
            seed,
            max_attempts,
            lambda s: expert_episode(s, env.unwrapped, on_step=record).success,
            "pusht expert",
            progress,
        )
    finally:
        env.close()
