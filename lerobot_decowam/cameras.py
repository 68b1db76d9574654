"""Camera frames of a batch as the model's video: cameras side by side at the policy's resolution.

LeRobot's FastWAM only looks for `observation.images.*` keys; this reads the
policy's declared image features instead, so single-camera environments whose
key is `observation.image` (PushT) work as well.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.policies.fastwam.modeling_fastwam import _resize_frames
from lerobot.utils.constants import OBS_IMAGE, OBS_IMAGES


def is_camera_key(key: str) -> bool:
    return key == OBS_IMAGE or (key.startswith(OBS_IMAGES + ".") and not key.endswith("_is_pad"))


def camera_video(batch: dict[str, Any], config) -> torch.Tensor:
    """`[B, 3, T, H, W]` in [0, 1] from `[B, 3, H, W]` (repeated over T) or `[B, T, 3, H, W]` frames."""
    keys = sorted(k for k in config.image_features if k in batch)
    if not keys:
        raise KeyError(f"The batch has none of the policy's cameras {sorted(config.image_features)}.")
    height, width = (int(v) for v in config.image_size)
    per_camera = (height, width // len(keys))
    frames = [_resize_frames(batch[key], per_camera) for key in keys]
    video = torch.cat(frames, dim=-1) if len(frames) > 1 else frames[0]
    if video.ndim == 4:
        return video.unsqueeze(2).repeat(1, 1, config.model_video_frames, 1, 1)
    if video.ndim == 5:
        return video.permute(0, 2, 1, 3, 4)
    raise ValueError(f"Camera frames must be [B, 3, H, W] or [B, T, 3, H, W], got {tuple(video.shape)}.")


def current_frame(batch: dict[str, Any], config) -> torch.Tensor:
    """The current frame x0 `[B, 3, H, W]` (frame 0 of a training-style batch)."""
    if "input_image" in batch:
        image = batch["input_image"]
        image = image.unsqueeze(0) if image.ndim == 3 else image
        return _resize_frames(image, tuple(int(v) for v in config.image_size))
    return camera_video(batch, config)[:, :, 0]


def future_frame_padding(batch: dict, config) -> torch.Tensor:
    """`[B, T]` True where a loaded frame lies past its episode's end (any camera's `*_is_pad`)."""
    keys = [f"{key}_is_pad" for key in config.image_features if f"{key}_is_pad" in batch]
    reference = next(batch[key] for key in config.image_features if key in batch)
    if not keys:
        return torch.zeros(reference.shape[:2], dtype=torch.bool, device=reference.device)
    return torch.stack([batch[key].bool() for key in keys]).any(dim=0)
