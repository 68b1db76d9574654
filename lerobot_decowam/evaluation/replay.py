"""Open-loop replay: predict from the current frame, state and instruction; compare with the recording.

The paper's protocol: a fixed set of samples from a fixed split, shared
normalization and inputs for every model. Action metrics are in normalized
units over the full 14-D interface (MSE, MAE, and the mean Euclidean error of
each action vector), and A-MSE also per embodiment factor (the arm channels,
joints and gripper, and the base-velocity channels); video metrics compare the
predicted future frames with the recorded ones in [0, 1] pixels (F-MSE, PSNR,
global SSIM). Sampling starts from the same seed for every checkpoint, so
models are compared on the same noise.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import partial
from pathlib import Path

import numpy as np
import torch
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_pre_post_processors
from tqdm import tqdm

from ..cameras import camera_video
from ..modeling_decowam import DecowamPolicy
from .frame_metrics import frame_mse, global_ssim, psnr
from .lpips_metric import load_lpips, lpips_distance

# FastWAM's default `inference_seed`: replay draws the noise a deployed checkpoint draws.
DEFAULT_SEED = 42


def future_frame_padding(batch: dict, config) -> torch.Tensor:
    """`[B, T]` True where a loaded frame lies past its episode's end (any camera's `*_is_pad`)."""
    keys = [f"{key}_is_pad" for key in config.image_features if f"{key}_is_pad" in batch]
    reference = next(batch[key] for key in config.image_features if key in batch)
    if not keys:
        return torch.zeros(reference.shape[:2], dtype=torch.bool, device=reference.device)
    return torch.stack([batch[key].bool() for key in keys]).any(dim=0)


@dataclass
class ReplayResult:
    samples: int
    a_mse: float
    a_mae: float
    a_l2: float
    # A-MSE of always predicting the dataset's mean action (zero in normalized units): the scale of A-MSE.
    a_mse_mean_action: float
    # A-MSE over the arm channels (arm joints and gripper) and over the base-velocity channels.
    a_mse_arm: float | None = None
    a_mse_base: float | None = None
    # Mean squared change between consecutive predicted actions over the recorded one's: 1 is as
    # smooth as the recording; residual sampling noise shows as a roughness well above 1.
    a_roughness: float | None = None
    f_mse: float | None = None
    psnr: float | None = None
    ssim: float | None = None
    lpips: float | None = None
    # Why LPIPS is missing from a replay with video metrics (its pretrained weights are not on disk).
    lpips_unavailable: str | None = None

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class ReplayExample:
    """One sample's prediction, for plots: normalized actions `[K, A]`, frames `[T, 3, H, W]`."""

    predicted_actions: np.ndarray
    recorded_actions: np.ndarray
    predicted_frames: np.ndarray | None
    recorded_frames: np.ndarray | None


def replay_samples(
    dataset: LeRobotDataset, episodes: list[int], count: int, horizon: int = 1, max_padding: float = 0.5
) -> list[int]:
    """`count` dataset indices spread evenly over `episodes` (deterministic).

    A sample whose `horizon`-step action chunk runs past its episode's end is scored only on
    the recorded part; samples whose chunk would be more than `max_padding` padding are left
    out, so the last seconds of every episode do not weigh in with a handful of valid actions.
    """
    indices = []
    for episode in episodes:
        start = int(dataset.meta.episodes["dataset_from_index"][episode])
        end = int(dataset.meta.episodes["dataset_to_index"][episode])
        last = end - 1 - int(max_padding * horizon) if horizon > 1 else end - 1
        indices.extend(range(start, max(start, last) + 1))
    if not indices:
        raise ValueError(f"Episodes {episodes} hold no frames.")
    positions = np.linspace(0, len(indices) - 1, num=min(count, len(indices))).round().astype(int)
    return [indices[p] for p in positions]


def load_replay_dataset(root: str | Path, repo_id: str, config) -> LeRobotDataset:
    """The dataset at `root`, loaded with the frames and actions the policy `config` is supervised on."""
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    return LeRobotDataset(
        repo_id, root=root, delta_timestamps=resolve_delta_timestamps(config, meta), video_backend="pyav"
    )


def load_policy(checkpoint: str | Path, seed: int = DEFAULT_SEED, device: str | None = None):
    """A DECOWAM checkpoint and its saved preprocessor, sampling from `seed` (on `device` if given).

    `seed` replaces the checkpoint's `inference_seed`, so every checkpoint samples from the same
    noise; `device` overrides the checkpoint's own (e.g. `cpu` for a checkpoint trained on `cuda`).
    """
    config = PreTrainedConfig.from_pretrained(checkpoint)
    config.inference_seed = seed
    if device is not None:
        config.device = device
    policy = DecowamPolicy.from_pretrained(checkpoint, config=config)
    overrides = {"device_processor": {"device": device}} if device is not None else {}
    preprocessor, _ = make_pre_post_processors(
        policy.config, pretrained_path=str(checkpoint), preprocessor_overrides=overrides
    )
    return policy, preprocessor


@torch.no_grad()
def replay(
    checkpoint: str | Path,
    dataset: LeRobotDataset,
    indices: list[int],
    batch_size: int = 4,
    with_video: bool = True,
    seed: int = DEFAULT_SEED,
    device: str | None = None,
) -> tuple[ReplayResult, ReplayExample]:
    """Replay metrics of the checkpoint at `checkpoint` on dataset `indices` (see `replay_policy`)."""
    policy, preprocessor = load_policy(checkpoint, seed, device)
    return replay_policy(policy, preprocessor, dataset, indices, batch_size, with_video)


@torch.no_grad()
def replay_policy(
    policy: DecowamPolicy,
    preprocessor,
    dataset: LeRobotDataset | list[dict],
    indices: list[int],
    batch_size: int = 4,
    with_video: bool = True,
) -> tuple[ReplayResult, ReplayExample]:
    """Replay metrics of `policy` on `dataset[i]` for `indices`, and the first sample's prediction.

    `dataset` is a LeRobotDataset loaded with the policy's delta timestamps, or a list of its items.
    """
    policy.eval()
    # The action error of each embodiment factor, over the channels the config gives it.
    factors = {
        name: channels
        for name, channels in (("a_mse_arm", policy.config.arm_indices), ("a_mse_base", policy.config.base_indices))
        if channels
    }
    sums: dict[str, float] = {}
    weight = 0.0
    steps_sq = {"predicted": 0.0, "recorded": 0.0}
    frame_errors: dict[str, list[float]] = {"f_mse": [], "psnr": [], "ssim": [], "lpips": []}
    metrics = [("f_mse", frame_mse), ("psnr", psnr), ("ssim", global_ssim)]
    lpips_unavailable = None
    if with_video:
        lpips_model, lpips_unavailable = load_lpips()
        if lpips_model is not None:
            metrics.append(("lpips", partial(lpips_distance, lpips_model)))
    example = None
    for start in tqdm(range(0, len(indices), batch_size), desc="replay", leave=False):
        items = [dataset[i] for i in indices[start : start + batch_size]]
        batch = {key: torch.stack([item[key] for item in items]) for key in items[0] if torch.is_tensor(items[0][key])}
        batch["task"] = [item["task"] for item in items]
        batch = preprocessor(batch)
        # Actions from the action-only sampler a deployed policy acts with, frames from the joint one.
        predicted = policy.predict_action_chunk(batch)
        recorded = batch["action"].to(predicted.device)
        valid = (
            (~batch["action_is_pad"]).to(predicted.dtype)
            if "action_is_pad" in batch
            else torch.ones(recorded.shape[:2], device=recorded.device)
        )
        error = predicted - recorded
        per_step = {
            "a_mse": error.pow(2).mean(dim=2),
            "a_mae": error.abs().mean(dim=2),
            "a_l2": error.norm(dim=2),
            "a_mse_mean_action": recorded.pow(2).mean(dim=2),
            **{name: error[..., channels].pow(2).mean(dim=2) for name, channels in factors.items()},
        }
        for name, values in per_step.items():
            sums[name] = sums.get(name, 0.0) + float((values * valid).sum())
        weight += float(valid.sum())
        pairs = valid[:, 1:] * valid[:, :-1]
        for name, chunk in (("predicted", predicted), ("recorded", recorded)):
            steps_sq[name] += float(((chunk[:, 1:] - chunk[:, :-1]).pow(2).mean(dim=2) * pairs).sum())
        frames = recorded_frames = None
        if with_video:
            frames = policy.predict_video(batch)
            recorded_frames = camera_video(batch, policy.config).permute(0, 2, 1, 3, 4)[:, 1:]
            # Future frames past the episode's end repeat its last frame: they are not scored.
            recorded_future = ~future_frame_padding(batch, policy.config)[:, 1:]
            for name, metric in metrics:
                frame_errors[name].extend(metric(frames, recorded_frames)[recorded_future].tolist())
        if example is None:
            example = ReplayExample(
                predicted[0].cpu().numpy(),
                recorded[0].cpu().numpy(),
                None if frames is None else frames[0].cpu().numpy(),
                None if recorded_frames is None else recorded_frames[0].cpu().numpy(),
            )
    result = ReplayResult(samples=len(indices), **{name: total / weight for name, total in sums.items()})
    if steps_sq["recorded"] > 0:
        result.a_roughness = steps_sq["predicted"] / steps_sq["recorded"]
    if frame_errors["f_mse"]:
        for name, values in frame_errors.items():
            if values:
                setattr(result, name, float(np.mean(values)))
        result.lpips_unavailable = lpips_unavailable
    return result, example
