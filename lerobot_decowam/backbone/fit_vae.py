"""Fit the `tiny` preset's small `AutoencoderKLWan` to a dataset's camera frames.

The seeded `tiny` VAE is random: its latents train the experts but decode to
noise. Fitting it to the dataset's own clips (reconstruction MSE) makes the
predicted future frames images, at the same 48-channel latent and 16x/4x
compression. The result is saved in diffusers' layout (`<out>/vae/`) with the
per-channel latent mean and std, which FastWAM's VAE wrapper standardizes with;
use it with `--policy.vae_kind=pretrained --policy.vae_model_id=<out>`.
"""

from __future__ import annotations

from pathlib import Path

import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.policies.fastwam.modeling_fastwam import _resize_frames
from tqdm import tqdm

from ..cameras import is_camera_key
from .frozen_parts import build_tiny_vae


def dataset_clips(
    root: str | Path, repo_id: str, size: tuple[int, int], frames: int, stride: int, episodes: list[int] | None = None
) -> torch.Tensor:
    """Every clip of `frames` frames `stride` apart inside one episode, starting every `stride` frames:
    `[N, 3, frames, H, W]` in [-1, 1], from `episodes` (all where None).

    Cameras sit side by side, each resized to `size[1] / num_cameras` wide, as the policy sees them.
    """
    dataset = LeRobotDataset(repo_id, root=root, video_backend="pyav")
    cameras = sorted(
        k for k, f in dataset.meta.features.items() if is_camera_key(k) and f["dtype"] in ("video", "image")
    )
    per_camera = (size[0], size[1] // len(cameras))
    stride = max(1, stride)
    clips = []
    for episode in range(dataset.meta.total_episodes) if episodes is None else episodes:
        start = int(dataset.meta.episodes["dataset_from_index"][episode])
        end = int(dataset.meta.episodes["dataset_to_index"][episode])
        # Clips start every `stride` frames and step by `stride`, so only every stride-th frame is read.
        video = torch.stack(
            [
                torch.cat([_resize_frames(dataset[i][key], per_camera) for key in cameras], dim=-1)
                for i in range(start, end, stride)
            ]
        )  # [ceil(T / stride), 3, H, W] in [0, 1]
        clips.extend(video[first : first + frames] for first in range(len(video) - frames + 1))
    if not clips:
        raise ValueError(f"No episode of {root} has {(frames - 1) * stride + 1} frames for a {frames}-frame clip.")
    return torch.stack(clips).permute(0, 2, 1, 3, 4) * 2.0 - 1.0


def fit_tiny_vae(
    clips: torch.Tensor, steps: int = 300, batch_size: int = 4, lr: float = 2e-3, seed: int = 0
) -> tuple[torch.nn.Module, list[float]]:
    """Train the seeded tiny `AutoencoderKLWan` to reconstruct `clips`; returns it and the loss curve."""
    vae = build_tiny_vae(torch.float32, "cpu").vae.train().requires_grad_(True)
    optimizer = torch.optim.AdamW(vae.parameters(), lr=lr)
    generator = torch.Generator().manual_seed(seed)
    losses = []
    for _ in tqdm(range(steps), desc="fitting VAE"):
        batch = clips[torch.randint(len(clips), (batch_size,), generator=generator)]
        latents = vae.encode(batch).latent_dist.mode()
        loss = (vae.decode(latents).sample - batch).pow(2).mean()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    return vae.eval().requires_grad_(False), losses


@torch.no_grad()
def save_fitted_vae(vae, clips: torch.Tensor, output: str | Path) -> Path:
    """Record the latents' per-channel mean and std in the VAE's config and save it to `<output>/vae/`."""
    latents = torch.cat([vae.encode(clips[i : i + 8]).latent_dist.mode() for i in range(0, min(len(clips), 64), 8)])
    channels = latents.transpose(0, 1).flatten(1)
    vae.register_to_config(
        latents_mean=channels.mean(dim=1).tolist(), latents_std=channels.std(dim=1).clamp(min=1e-3).tolist()
    )
    vae.save_pretrained(Path(output) / "vae")
    return Path(output)
