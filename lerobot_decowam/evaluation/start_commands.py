"""Whether a policy's base commands follow what its cameras see: its first commands of every episode.

At an episode's first frame the robot stands still in its home pose and every episode has the same
instruction, so the camera images are the only input that sets one episode's command apart from
another's. A policy that does not see where the object is commands about the same base motion in every
episode. Its replay A-MSE can still be low, since most frames' commands follow from the state. Per
channel, the fit of the predicted commands on the recorded ones across episodes gives its `gain` (0: it
ignores the images, 1: it follows them in full), its `bias` and their correlation.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from .replay import chunk_start, collate_items


@dataclass(frozen=True)
class ChannelFit:
    """Predicted against recorded mean command of one channel over episodes, in the action's own units."""

    channel: str
    gain: float  # least-squares slope of predicted on recorded
    bias: float  # mean predicted minus mean recorded
    correlation: float
    recorded_std: float
    predicted_std: float

    def as_dict(self) -> dict:
        return asdict(self)


def fit_channel(channel: str, predicted: np.ndarray, recorded: np.ndarray) -> ChannelFit:
    """The fit of `predicted` `[E]` on `recorded` `[E]`; needs two episodes whose recorded values differ."""
    predicted, recorded = np.asarray(predicted, dtype=float), np.asarray(recorded, dtype=float)
    if predicted.shape != recorded.shape or predicted.ndim != 1:
        raise ValueError(f"`predicted` and `recorded` must both be [E], got {predicted.shape} and {recorded.shape}.")
    spread = recorded - recorded.mean()
    if float(spread @ spread) == 0:
        raise ValueError(f"The recorded `{channel}` commands are the same in every episode: nothing to follow.")
    centred = predicted - predicted.mean()
    gain = float(centred @ spread / (spread @ spread))
    scale = float(np.sqrt((centred @ centred) * (spread @ spread)))
    return ChannelFit(
        channel=channel,
        gain=gain,
        bias=float(predicted.mean() - recorded.mean()),
        correlation=float(centred @ spread / scale) if scale > 0 else 0.0,
        recorded_std=float(recorded.std()),
        predicted_std=float(predicted.std()),
    )


def base_channels(names: list[str]) -> list[int]:
    """The action channels the converter names `base_*` (the base's velocity commands)."""
    channels = [i for i, name in enumerate(names) if name.startswith("base_")]
    if not channels:
        raise ValueError(f"No action channel is named `base_*` among {names}: no base commands to check.")
    return channels


@torch.no_grad()
def start_commands(
    policy,
    preprocessor,
    postprocessor,
    dataset: LeRobotDataset,
    episodes: list[int],
    steps: int,
    batch_size: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """(predicted, recorded) `[E, A]`: each episode's mean command over its first `steps` actions, unnormalized.

    `dataset` is loaded with the policy's delta timestamps (see `replay.load_replay_dataset`).
    """
    if steps < 1:
        raise ValueError(f"`steps` must be at least 1, got {steps}.")
    policy.eval()
    start = chunk_start(policy.config)
    first_frames = [int(dataset.meta.episodes["dataset_from_index"][e]) for e in episodes]
    predicted, recorded = [], []
    for first in range(0, len(first_frames), batch_size):
        raw = collate_items([dataset[i] for i in first_frames[first : first + batch_size]])
        batch = preprocessor(dict(raw))
        if hasattr(policy, "reset"):
            policy.reset()
        chunk = postprocessor(policy.predict_action_chunk(batch)).float().cpu()
        if chunk.shape[1] < steps:
            raise ValueError(f"The policy predicts {chunk.shape[1]} actions per chunk, fewer than `steps`={steps}.")
        predicted.append(chunk[:, :steps].mean(1))
        recorded.append(raw["action"][:, start : start + steps].float().mean(1))
    return torch.cat(predicted).numpy(), torch.cat(recorded).numpy()
