"""A small LeRobotDataset in the ARMDOG interface, written with LeRobot's own writer.

A bright square moves with the commanded arm and base velocities, so video and
actions are related and a few training steps can reduce both losses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

NAMES = [f"arm_{i}" for i in range(6)] + ["gripper", "base_vx", "base_vy", "base_wz"] + [f"pad_{i}" for i in range(4)]
TASKS = ["pick up the box", "push the box to the left"]


def make_toy_dataset(
    root: Path,
    episodes: int = 2,
    frames: int = 60,
    size: tuple[int, int] = (64, 64),
    fps: int = 15,
    camera: str = "video",
) -> Path:
    """`episodes` episodes of `frames` frames with one camera, stored as `camera` ("video" or "image")."""
    features = {
        "observation.images.head": {"dtype": camera, "shape": (*size, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (14,), "names": NAMES},
        "action": {"dtype": "float32", "shape": (14,), "names": NAMES},
    }
    dataset = LeRobotDataset.create(repo_id="local/toy", fps=fps, features=features, root=root, robot_type="armdog")
    rng = np.random.default_rng(0)
    height, width = size
    for episode in range(episodes):
        phase = rng.uniform(0, 2 * np.pi)
        t = np.arange(frames) / fps
        arm = np.stack([np.sin(t * (1 + j * 0.3) + phase) for j in range(6)], axis=1)
        gripper = (np.sin(t + phase) > 0).astype(np.float64)[:, None]
        base = np.stack([0.3 * np.cos(0.5 * t + phase), 0.2 * np.sin(0.7 * t), 0.1 * np.ones_like(t)], axis=1)
        action = np.concatenate([arm, gripper, base, np.zeros((frames, 4))], axis=1).astype(np.float32)
        state = np.roll(action, 1, axis=0)
        state[0] = action[0]
        for i in range(frames):
            image = np.full((height, width, 3), 30, dtype=np.uint8)
            y = int((0.5 + 0.35 * arm[i, 0]) * (height - 12))
            x = int((0.5 + 0.35 * np.tanh(base[: i + 1, 0].sum() / fps)) * (width - 12))
            image[y : y + 12, x : x + 12] = (250, 200, 40)
            dataset.add_frame(
                {
                    "observation.images.head": image,
                    "observation.state": state[i],
                    "action": action[i],
                    "task": TASKS[episode % len(TASKS)],
                }
            )
        dataset.save_episode()
    dataset.finalize()
    return Path(root)
