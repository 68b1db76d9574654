"""Open-loop replay: predict from the current observation and instruction; compare with the recording.

The paper's protocol: a fixed set of samples from a fixed split, the same inputs and one
normalization for every model. Any LeRobot policy with `predict_action_chunk` can be scored
(DECOWAM, FastWAM, ACT, Diffusion Policy): each reads the dataset through its own delta
timestamps and preprocessor, its chunk is unnormalized with its own statistics and scored in
the dataset's normalized units over the steps every compared policy predicts. Action metrics
are MSE, MAE and the mean Euclidean error of each action vector over the full interface, A-MSE
per embodiment factor (arm joints and gripper; base velocity) and the chunk's roughness; video
metrics (policies with `predict_video`) compare the predicted future frames with the recorded
ones in [0, 1] pixels (F-MSE, PSNR, global SSIM, LPIPS). Sampling starts from the same seed for
every checkpoint, so models are compared on the same noise.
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
from lerobot.policies.factory import get_policy_class, make_pre_post_processors
from lerobot.utils.import_utils import register_third_party_plugins
from tqdm import tqdm

from .. import configuration_decowam  # noqa: F401  (registers the `decowam` policy type)
from ..cameras import camera_video, future_frame_padding
from .frame_metrics import frame_mse, global_ssim, psnr
from .lpips_metric import load_lpips, lpips_distance

# FastWAM's default `inference_seed`: replay draws the noise a deployed checkpoint draws.
DEFAULT_SEED = 42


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
    """(policy, preprocessor, postprocessor) of any LeRobot checkpoint, sampling from `seed` where it can.

    `seed` replaces a flow-matching checkpoint's `inference_seed`, so every checkpoint samples
    from the same noise (others are seeded through torch); `device` overrides the checkpoint's own.
    """
    register_third_party_plugins()  # other installed policy plugins, as lerobot-eval does
    config = PreTrainedConfig.from_pretrained(checkpoint)
    if hasattr(config, "inference_seed"):
        config.inference_seed = seed
    if device is not None:
        config.device = device
    policy = get_policy_class(config.type).from_pretrained(checkpoint, config=config)
    overrides = {"device_processor": {"device": device}} if device is not None else {}
    preprocessor, postprocessor = make_pre_post_processors(
        policy.config, pretrained_path=str(checkpoint), preprocessor_overrides=overrides
    )
    return policy, preprocessor, postprocessor


def chunk_start(config) -> int:
    """Where the current step sits in the policy's loaded action window (Diffusion Policy loads past ones)."""
    indices = list(config.action_delta_indices or [0])
    return indices.index(0) if 0 in indices else 0


def collate_items(items: list[dict]) -> dict:
    """LeRobotDataset items as one batch: tensors stacked, task strings listed."""
    batch = {key: torch.stack([item[key] for item in items]) for key in items[0] if torch.is_tensor(items[0][key])}
    batch["task"] = [item["task"] for item in items]
    return batch


@dataclass
class Replayed:
    """One policy's predictions on the replay samples, before scoring.

    Actions are `[N, K, A]` in the scoring units (the dataset's normalized units, or the policy's
    own where no dataset statistics were given); `valid` `[N, K]` marks recorded (unpadded) steps.
    """

    predicted: torch.Tensor
    recorded: torch.Tensor
    valid: torch.Tensor
    frame_errors: dict[str, list[float]]
    lpips_unavailable: str | None
    example_frames: tuple[np.ndarray, np.ndarray] | None


@torch.no_grad()
def replay(
    checkpoint: str | Path,
    dataset: LeRobotDataset,
    indices: list[int],
    batch_size: int = 4,
    with_video: bool = True,
    seed: int = DEFAULT_SEED,
    device: str | None = None,
    factors: dict[str, list[int]] | None = None,
) -> tuple[ReplayResult, ReplayExample]:
    """Replay metrics of the checkpoint at `checkpoint` on dataset `indices` in the dataset's units."""
    policy, preprocessor, postprocessor = load_policy(checkpoint, seed, device)
    torch.manual_seed(seed)
    replayed = predict_samples(
        policy, preprocessor, dataset, indices, batch_size, with_video, postprocessor, dataset.meta.stats
    )
    return score(replayed, factors if factors is not None else factor_channels(policy.config))


def factor_channels(config) -> dict[str, list[int]]:
    """The action channels of each embodiment factor a config names (DECOWAM's channel roles)."""
    roles = (("a_mse_arm", getattr(config, "arm_indices", [])), ("a_mse_base", getattr(config, "base_indices", [])))
    return {name: list(channels) for name, channels in roles if channels}


def _normalizer(stats: dict, device) -> tuple[torch.Tensor, torch.Tensor]:
    mean = torch.as_tensor(np.asarray(stats["action"]["mean"]), dtype=torch.float32, device=device)
    std = torch.as_tensor(np.asarray(stats["action"]["std"]), dtype=torch.float32, device=device)
    return mean, std + 1e-8  # LeRobot's MEAN_STD epsilon


@torch.no_grad()
def predict_samples(
    policy,
    preprocessor,
    dataset: LeRobotDataset | list[dict],
    indices: list[int],
    batch_size: int = 4,
    with_video: bool = True,
    postprocessor=None,
    dataset_stats: dict | None = None,
) -> Replayed:
    """Run `policy` on `dataset[i]` for `indices` (a LeRobotDataset loaded with its delta timestamps, or items).

    With `postprocessor` and `dataset_stats`, chunks are unnormalized with the policy's own statistics
    and normalized with the dataset's, and so are the recorded actions; otherwise both stay in the
    policy's normalized units.
    """
    policy.eval()
    start = chunk_start(policy.config)
    predicted_all, recorded_all, valid_all = [], [], []
    frame_errors: dict[str, list[float]] = {"f_mse": [], "psnr": [], "ssim": [], "lpips": []}
    metrics = [("f_mse", frame_mse), ("psnr", psnr), ("ssim", global_ssim)]
    with_video = with_video and hasattr(policy, "predict_video")
    lpips_unavailable = None
    if with_video:
        lpips_model, lpips_unavailable = load_lpips()
        if lpips_model is not None:
            metrics.append(("lpips", partial(lpips_distance, lpips_model)))
    in_dataset_units = postprocessor is not None and dataset_stats is not None
    if in_dataset_units:
        mean, std = _normalizer(dataset_stats, "cpu")
    example_frames = None
    for first in tqdm(range(0, len(indices), batch_size), desc="replay", leave=False):
        raw = collate_items([dataset[i] for i in indices[first : first + batch_size]])
        batch = preprocessor(dict(raw))
        if hasattr(policy, "reset"):
            policy.reset()  # policies that queue observations or actions start afresh on every sample
        # Actions from the action-only sampler a deployed policy acts with, frames from the joint one.
        predicted = policy.predict_action_chunk(batch)
        if in_dataset_units:
            predicted = (postprocessor(predicted).float().cpu() - mean) / std
            recorded = (raw["action"][:, start:].float() - mean) / std
        else:
            recorded = batch["action"][:, start:].to(predicted.device)
        pad = batch.get("action_is_pad")
        valid = (~pad[:, start:]).float() if pad is not None else torch.ones(recorded.shape[:2])
        steps = min(predicted.shape[1], recorded.shape[1])
        predicted_all.append(predicted[:, :steps].float().cpu())
        recorded_all.append(recorded[:, :steps].float().cpu())
        valid_all.append(valid[:, :steps].float().cpu())
        if with_video:
            frames = policy.predict_video(batch)
            recorded_frames = camera_video(batch, policy.config).permute(0, 2, 1, 3, 4)[:, 1:]
            # Future frames past the episode's end repeat its last frame: they are not scored.
            recorded_future = ~future_frame_padding(batch, policy.config)[:, 1:]
            for name, metric in metrics:
                frame_errors[name].extend(metric(frames, recorded_frames)[recorded_future].tolist())
            if example_frames is None:
                example_frames = (frames[0].cpu().numpy(), recorded_frames[0].cpu().numpy())
    steps = min(chunk.shape[1] for chunk in predicted_all)
    return Replayed(
        torch.cat([c[:, :steps] for c in predicted_all]),
        torch.cat([c[:, :steps] for c in recorded_all]),
        torch.cat([c[:, :steps] for c in valid_all]),
        frame_errors,
        lpips_unavailable if with_video else None,
        example_frames,
    )


def score(
    replayed: Replayed, factors: dict[str, list[int]], horizon: int | None = None
) -> tuple[ReplayResult, ReplayExample]:
    """Replay metrics over the first `horizon` steps of every chunk (all it predicted if None)."""
    steps = replayed.predicted.shape[1] if horizon is None else min(horizon, replayed.predicted.shape[1])
    predicted, recorded = replayed.predicted[:, :steps], replayed.recorded[:, :steps]
    valid = replayed.valid[:, :steps]
    error = predicted - recorded
    per_step = {
        "a_mse": error.pow(2).mean(dim=2),
        "a_mae": error.abs().mean(dim=2),
        "a_l2": error.norm(dim=2),
        "a_mse_mean_action": recorded.pow(2).mean(dim=2),
        **{name: error[..., channels].pow(2).mean(dim=2) for name, channels in factors.items()},
    }
    weight = float(valid.sum())
    result = ReplayResult(
        samples=len(predicted), **{name: float((values * valid).sum()) / weight for name, values in per_step.items()}
    )
    pairs = valid[:, 1:] * valid[:, :-1]
    rough = [float(((c[:, 1:] - c[:, :-1]).pow(2).mean(dim=2) * pairs).sum()) for c in (predicted, recorded)]
    if rough[1] > 0:
        result.a_roughness = rough[0] / rough[1]
    if replayed.frame_errors["f_mse"]:
        for name, values in replayed.frame_errors.items():
            if values:
                setattr(result, name, float(np.mean(values)))
        result.lpips_unavailable = replayed.lpips_unavailable
    frames = replayed.example_frames
    example = ReplayExample(
        predicted[0].numpy(),
        recorded[0].numpy(),
        None if frames is None else frames[0],
        None if frames is None else frames[1],
    )
    return result, example
