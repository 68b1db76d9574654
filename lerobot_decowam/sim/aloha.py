"""Record a short ALOHA dataset locally (no Hub download) for integration runs in `lerobot-eval`.

The commands are the measured joint positions plus a slow sinusoidal sweep, so
the arms move without a task expert; the keys match `--env.type=aloha`:
`observation.images.top` (480x640), `observation.state` and `action` (14-D).
Scripted expert demonstrations need the mocap end-effector tasks; this is not one.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .recording import record_rollouts

FPS = 50
TASKS = {"transfer_cube": "AlohaTransferCube-v0", "insertion": "AlohaInsertion-v0"}
JOINT_NAMES = [
    f"{side}_{joint}"
    for side in ("left", "right")
    for joint in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
]


def record_aloha_dataset(
    root: str | Path,
    task: str = "transfer_cube",
    episodes: int = 1,
    steps: int = 20,
    seed: int = 0,
    repo_id: str = "local/aloha_sweep",
) -> Path:
    """Write `episodes` episodes of `steps` steps of ALOHA `task` to a LeRobotDataset at `root`."""
    import gym_aloha  # noqa: F401  (registers the environments)
    import gymnasium as gym

    features = {
        "observation.images.top": {"dtype": "video", "shape": (480, 640, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (14,), "names": JOINT_NAMES},
        "action": {"dtype": "float32", "shape": (14,), "names": JOINT_NAMES},
    }
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=features, root=root, robot_type="aloha")
    env = gym.make(f"gym_aloha/{TASKS[task]}", obs_type="pixels_agent_pos")
    phases = [np.random.default_rng(seed + episode).uniform(0, 2 * np.pi, size=14) for episode in range(episodes)]

    def sweep(obs, episode: int, step: int) -> np.ndarray:
        offset = 0.05 * np.sin(2 * np.pi * step / FPS + phases[episode])
        return np.clip(obs["agent_pos"] + offset, -1.0, 1.0).astype(np.float32)

    return record_rollouts(
        env,
        dataset,
        episodes,
        steps,
        seed,
        act=sweep,
        frame=lambda obs: {
            "observation.images.top": obs["pixels"]["top"],
            "observation.state": obs["agent_pos"].astype(np.float32),
        },
        task=task,
    )
