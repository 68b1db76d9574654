"""Can the model learn at all? Fit one recorded episode and replay that same episode.

A fresh Stage-1 policy is built for the dataset with LeRobot's `make_policy`, trained with its
own processor, optimizer preset (and scheduler preset, if any) and gradient clipping on the
samples of one episode, which are decoded once and kept in memory. Every `eval_every` steps
it is replayed on a fixed, evenly spread set of that episode's samples (`replay.predict_samples`). A
working pipeline drives the action error far below that of always predicting the mean
action; a broken normalization, loss wiring or sampler does not, whatever the step count.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors
from tqdm import tqdm

from ..configuration_decowam import DecowamConfig
from .replay import collate_items, factor_channels, predict_samples, score


@dataclass
class FitCurve:
    """Replay of the fitted episode at `steps`; `losses` holds each logged loss term per training step."""

    episode: int
    samples: int
    steps: list[int] = field(default_factory=list)
    a_mse: list[float] = field(default_factory=list)
    a_roughness: list[float] = field(default_factory=list)
    a_mse_mean_action: float = float("nan")
    losses: dict[str, list[float]] = field(default_factory=dict)

    @property
    def relative_a_mse(self) -> list[float]:
        """A-MSE over that of always predicting the mean action, at each replay."""
        return [value / self.a_mse_mean_action for value in self.a_mse]

    def as_dict(self) -> dict:
        return {**asdict(self), "relative_a_mse": self.relative_a_mse}


def fit_episode(
    dataset_root: str | Path,
    repo_id: str,
    config: DecowamConfig,
    episode: int = 0,
    steps: int = 1600,
    batch_size: int = 4,
    frames: int | None = None,
    eval_every: int = 100,
    eval_samples: int = 16,
    seed: int = 0,
) -> FitCurve:
    """Train `config` (Stage 1) on episode `episode` (its first `frames` samples, if given); see the module."""
    if config.stage != 1:
        raise ValueError(f"The fit check trains a Stage-1 backbone from scratch; got stage={config.stage}.")
    torch.manual_seed(seed)
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    if not 0 <= episode < meta.total_episodes:
        raise ValueError(f"Episode {episode} is not in {dataset_root}, which holds {meta.total_episodes}.")
    policy = make_policy(config, ds_meta=meta)
    dataset = LeRobotDataset(
        repo_id,
        root=dataset_root,
        episodes=[episode],
        delta_timestamps=resolve_delta_timestamps(config, meta),
        video_backend="pyav",
    )
    preprocessor, _ = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    count = len(dataset) if frames is None else min(frames, len(dataset))
    items = [dataset[i] for i in tqdm(range(count), desc="decode episode", leave=False)]
    replayed = np.linspace(0, count - 1, num=min(eval_samples, count)).round().astype(int).tolist()

    optimizer_config = policy.config.get_optimizer_preset()
    params = policy.get_optim_params()
    optimizer = optimizer_config.build(params)
    scheduler_config = policy.config.get_scheduler_preset()
    scheduler = scheduler_config.build(optimizer, steps) if scheduler_config is not None else None
    curve = FitCurve(episode=episode, samples=len(replayed))
    rng = np.random.default_rng(seed)

    def replay_now(step: int) -> None:
        result, _ = score(
            predict_samples(policy, preprocessor, items, replayed, with_video=False), factor_channels(policy.config)
        )
        curve.steps.append(step)
        curve.a_mse.append(result.a_mse)
        curve.a_roughness.append(result.a_roughness)
        curve.a_mse_mean_action = result.a_mse_mean_action
        policy.train()

    policy.train()
    for step in tqdm(range(1, steps + 1), desc="fit", unit="step"):
        batch = preprocessor(collate_items([items[i] for i in rng.integers(0, count, batch_size)]))
        loss, info = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, optimizer_config.grad_clip_norm)
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        for name, value in {"loss": float(loss.detach()), **info}.items():
            curve.losses.setdefault(name, []).append(float(value))
        if step % eval_every == 0 or step == steps:
            replay_now(step)
    return curve
