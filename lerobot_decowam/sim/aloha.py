"""Record a short ALOHA dataset locally (no Hub download) for integration runs in `lerobot-eval`.

By default the commands are the measured joint positions plus a slow sinusoidal
sweep, so the arms move without a task expert; `policy="expert"` records the scripted
demonstrations of `aloha_expert` instead. The keys match `--env.type=aloha`:
`observation.images.top` (480x640), `observation.state` and `action` (14-D).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .recording import Recording, record_rollouts, record_successes

FPS = 50
TASKS = {"transfer_cube": "AlohaTransferCube-v0", "insertion": "AlohaInsertion-v0"}
JOINT_NAMES = [
    f"{side}_{joint}"
    for side in ("left", "right")
    for joint in ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate", "gripper")
]
FEATURES = {  # what `--env.type=aloha` produces
    "observation.images.top": {"dtype": "video", "shape": (480, 640, 3), "names": ["height", "width", "channels"]},
    "observation.state": {"dtype": "float32", "shape": (14,), "names": JOINT_NAMES},
    "action": {"dtype": "float32", "shape": (14,), "names": JOINT_NAMES},
}


def record_aloha_dataset(
    root: str | Path,
    task: str = "transfer_cube",
    episodes: int = 1,
    steps: int = 20,
    seed: int = 0,
    repo_id: str = "local/aloha_sweep",
    policy: str = "sweep",
) -> Path:
    """Write `episodes` episodes of ALOHA `task` to a LeRobotDataset at `root`.

    `policy="sweep"`: `steps` steps per episode of the sinusoidal sweep, seeds `seed + episode`.
    `policy="expert"`: successful scripted demonstrations of `aloha_expert` (`record_expert_dataset`),
    each `aloha_waypoints.EPISODE_STEPS` long whatever `steps` says, from seeds `seed`, `seed + 1`, ...
    """
    import gym_aloha  # noqa: F401  (registers the environments)
    import gymnasium as gym

    if policy == "expert":
        return record_expert_dataset(root, task, episodes, seed, repo_id).root
    if policy != "sweep":
        raise ValueError(f"unknown policy {policy!r}; expected 'sweep' or 'expert'")
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=FEATURES, root=root, robot_type="aloha")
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


def record_expert_dataset(
    root: str | Path,
    task: str = "transfer_cube",
    episodes: int = 1,
    seed: int = 0,
    repo_id: str = "local/aloha_expert",
    max_attempts: int | None = None,
    frames: int | None = None,
    progress: bool = False,
) -> Recording:
    """Write `episodes` successful expert episodes of `task` to a LeRobotDataset at `root`.

    Seeds `seed`, `seed + 1`, ... are tried in order, at most `max_attempts` (default `2 * episodes`);
    a seed is rendered and written only when its unrendered replay succeeded, and dropped if the
    rendered replay (the same physics) somehow does not. Features as `--env.type=aloha`, fps 50,
    task string `task`, `EPISODE_STEPS` frames per episode, or only the first `frames` of them
    (quick checks: rendering costs about 0.1 s per frame; success is still judged on the whole replay).
    """
    from .aloha_expert import CAMERA, MAX_REWARD, expert_episode, replay

    if frames is not None and frames < 1:
        raise ValueError(f"frames must be positive, got {frames}")
    dataset = LeRobotDataset.create(repo_id=repo_id, fps=FPS, features=FEATURES, root=root, robot_type="aloha")

    def attempt(episode_seed: int) -> bool:
        episode = expert_episode(task, episode_seed)
        if not episode.success:
            return False
        best = 0.0
        written = len(episode.actions) if frames is None else min(frames, len(episode.actions))
        steps = replay(task, episode.seed, episode.actions, cameras=(CAMERA,), render_steps=written)
        for t, ((observation, reward), action) in enumerate(zip(steps, episode.actions, strict=True)):
            best = max(best, reward)
            if t >= written:
                continue
            frame = {
                "observation.images.top": observation["images"][CAMERA],
                "observation.state": observation["qpos"].astype(np.float32),
                "action": action.astype(np.float32),
                "task": task,
            }
            dataset.add_frame(frame)
        return best == MAX_REWARD

    return record_successes(dataset, episodes, seed, max_attempts, attempt, f"expert {task}", progress)
