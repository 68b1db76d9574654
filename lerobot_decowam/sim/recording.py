"""Record scripted rollouts of a gymnasium environment into a LeRobotDataset with LeRobot's writer."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.datasets.lerobot_dataset import LeRobotDataset

Observation = dict[str, Any]


@dataclass(frozen=True)
class Recording:
    """An expert recording: only the episodes that succeeded are written."""

    root: Path
    kept: int  # episodes written
    attempted: int  # seeds tried


def record_rollouts(
    env,
    dataset: LeRobotDataset,
    episodes: int,
    steps: int,
    seed: int,
    act: Callable[[Observation, int, int], np.ndarray],
    frame: Callable[[Observation], dict[str, Any]],
    task: str,
) -> Path:
    """Roll out `act(obs, episode, step)` for `steps` steps per episode, seeds `seed + episode`.

    `frame(obs)` maps an observation to the dataset's observation features; the
    action and `task` are added to it. The environment is closed and the dataset
    finalized whatever happens.
    """
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            for step in range(steps):
                action = act(obs, episode, step)
                dataset.add_frame({**frame(obs), "action": action, "task": task})
                obs, *_ = env.step(action)
            dataset.save_episode()
    finally:
        env.close()
        dataset.finalize()
    return Path(dataset.root)


def record_successes(
    dataset: LeRobotDataset,
    episodes: int,
    seed: int,
    max_attempts: int | None,
    attempt: Callable[[int], bool],
    desc: str,
    progress: bool = False,
) -> Recording:
    """Keep `episodes` successful episodes: `attempt(seed)` adds one episode's frames to `dataset` and says
    whether it succeeded; a failed one's frames are discarded.

    Seeds `seed`, `seed + 1`, ... are tried in order, at most `max_attempts` (default `2 * episodes`).
    The dataset is finalized whatever happens.
    """
    from tqdm import tqdm

    max_attempts = 2 * episodes if max_attempts is None else max_attempts
    kept = attempted = 0
    bar = tqdm(total=episodes, desc=desc, unit="episode", disable=not progress)
    try:
        while kept < episodes and attempted < max_attempts:
            succeeded = attempt(seed + attempted)
            attempted += 1
            if succeeded:
                dataset.save_episode()
                kept += 1
                bar.update()
            else:
                dataset.clear_episode_buffer()
            bar.set_postfix(attempted=attempted)
    finally:
        bar.close()
        dataset.finalize()
    return Recording(Path(dataset.root), kept, attempted)
