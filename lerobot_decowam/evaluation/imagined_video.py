"""The model's imagined future as a video beside each `lerobot-eval` rollout.

LeRobot's eval collects `policy.last_predicted_latents` after every `select_action`,
concatenates them along dim 2 (time) over a rollout and passes the result to
`policy.decode_predicted_latents`, which must return `[T, H, W, 3]` uint8 frames for
`pred_episode_*.mp4`. DECOWAM hands over frames it has already decoded, one chunk at a
time: decoding the concatenated latents with Wan's causal VAE would blend the chunks
into each other at their boundaries.
"""

from __future__ import annotations

import torch
from torch import Tensor


def imagined_timeline(frames: Tensor, action_horizon: int, n_action_steps: int) -> Tensor:
    """`[B, 3, n_action_steps, H, W]`: for each executed step, the predicted frame nearest to it in time.

    `frames` is `[B, T, 3, H, W]` from the joint sampler: the current frame, then T - 1
    predicted frames evenly spread over the `action_horizon` actions of the chunk.
    """
    if frames.ndim != 5 or frames.shape[2] != 3:
        raise ValueError(f"frames must be [B, T, 3, H, W], got {tuple(frames.shape)}.")
    if not 0 < n_action_steps <= action_horizon:
        raise ValueError(f"n_action_steps must be in 1..action_horizon={action_horizon}, got {n_action_steps}.")
    stride = action_horizon / max(frames.shape[1] - 1, 1)
    # Nearest frame, ties to the later one (`torch.round` would round half to even and space them unevenly).
    index = torch.floor(torch.arange(n_action_steps) / stride + 0.5).long().clamp(max=frames.shape[1] - 1)
    return frames[:, index].permute(0, 2, 1, 3, 4).contiguous()


def video_frames(timeline: Tensor) -> Tensor:
    """`[B, 3, T, H, W]` in [0, 1] -> `[T, H, B * W, 3]` uint8 on the CPU, the batch side by side."""
    if timeline.ndim != 5 or timeline.shape[1] != 3:
        raise ValueError(f"predicted frames must be [B, 3, T, H, W], got {tuple(timeline.shape)}.")
    pixels = (timeline.detach().float().clamp(0.0, 1.0) * 255.0).round().to(torch.uint8).cpu()
    return pixels.permute(2, 3, 0, 4, 1).flatten(2, 3).contiguous()  # T, H, B, W, 3 -> T, H, B * W, 3
