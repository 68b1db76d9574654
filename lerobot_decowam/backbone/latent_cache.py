"""VAE latents of a dataset computed once, so training neither decodes nor re-encodes the same clips.

The VAE is frozen in both stages, so the latents of the clip a training sample starts at are
the same every epoch. `build_latent_cache` encodes every dataset index's clip (the policy's
`model_video_frames` frames, padded as LeRobot pads them) once and writes them, with each
clip's frame padding mask, to `meta/decowam/latents-<key>.safetensors`. A policy trained with
`--policy.latent_cache=<that file>` then loads only the current camera frame per sample (the
cached latents replace the future frames) and looks its latents up by the sample's `index`.

The cache is tied to what produced it: the VAE (kind, id and pinned hash), the image size,
the cameras, the frame offsets and the dataset's metadata files. A cache that differs in any
of them is refused with one sentence; one that matches is reused rather than encoded again.
It is a training-time input only and is not saved with checkpoints. Its size is
`frames x 48 x latent frames x h x w` floats: about 18 KB a frame at `tiny` with 64x128
images, far too much at the paper's 320x384 (a GPU encodes those fast).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Iterator
from pathlib import Path

import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.feature_utils import get_delta_indices
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.datasets.video_utils import decode_video_frames
from safetensors import safe_open
from safetensors.torch import save_file
from tqdm import tqdm

from ..cameras import camera_video, future_frame_padding

CACHE_DIR = Path("meta") / "decowam"


def dataset_fingerprint(root: str | Path) -> str:
    """sha256 over the dataset's `meta/info.json` and episode metadata (frame counts, statistics, videos)."""
    meta = Path(root) / "meta"
    digest = hashlib.sha256()
    for path in [meta / "info.json", *sorted((meta / "episodes").rglob("*.parquet"))]:
        digest.update(path.relative_to(meta).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


# What a key without the entry was built with.
KEY_DEFAULTS = {"camera_views": 1}


def cache_key(config, dataset_root: str | Path) -> dict:
    """Everything the cached latents depend on, as JSON-friendly values.

    A pretrained VAE is named by the hash of its weights once the policy has pinned it, so a copy
    of the same fitted VAE in another folder reuses the cache, and one refitted in place does not.
    """
    pinned = config.vae_sha256 is not None
    source = config.vae_model_id if config.vae_kind == "pretrained" and not pinned else None
    # Only a separate encoding adds its entry (`KEY_DEFAULTS`), so caches built before it keep their keys.
    views = {"camera_views": config.camera_views} if config.camera_views > 1 else {}
    return {
        **views,
        "vae": [config.vae_kind, source, config.vae_sha256],
        "image_size": list(config.image_size),
        "cameras": sorted(config.image_features),
        "frames": config.model_video_frames,
        "frame_stride": config.action_video_freq_ratio,
        "dataset": dataset_fingerprint(dataset_root),
    }


def _key_digest(key: dict) -> str:
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def stored_key(path: str | Path) -> dict:
    """The key a cache file was built for (`cache_key`), `{}` for a file without one."""
    with safe_open(str(path), framework="pt") as handle:
        return json.loads((handle.metadata() or {}).get("key", "{}"))


def build_seconds(path: str | Path) -> float | None:
    """How long encoding the cache at `path` took, where it says (caches built before this was kept do not)."""
    with safe_open(str(path), framework="pt") as handle:
        seconds = (handle.metadata() or {}).get("seconds")
    return None if seconds is None else float(seconds)


def _as_float(frames: torch.Tensor) -> torch.Tensor:
    """Frames in [0, 1], converted from uint8 as LeRobot's decoder converts them."""
    return frames.type(torch.float32) / 255 if frames.dtype == torch.uint8 else frames


def episode_clips(
    dataset: LeRobotDataset, cameras: list[str], offsets: dict[str, list[int]], episode: int, batch_size: int
) -> Iterator[tuple[torch.Tensor, dict[str, torch.Tensor]]]:
    """Batches `(dataset indices [B], {camera: clips [B, F, 3, H, W], camera_is_pad: [B, F]})` of every
    index of `episode`, each clip at the frame `offsets` of its index.

    The clips and padding are those `dataset` gives with the same delta timestamps (clamped to the
    episode, padded past its ends), but each frame of the episode is decoded once, not once per clip
    that shows it: with 5-9 frames per clip, decoding is otherwise more than half of the cache's time.
    """
    meta = dataset.meta
    record = meta.episodes[episode]
    start, end = record["dataset_from_index"], record["dataset_to_index"]
    timestamps = [float(t) for t in dataset.hf_dataset.select(range(start, end))["timestamp"]]
    indices = torch.arange(start, end)
    frames, query, padding = {}, {}, {}
    for camera in cameras:
        if camera in meta.video_keys:
            shift = record[f"videos/{camera}/from_timestamp"]
            path = dataset.root / meta.get_video_file_path(episode, camera)
            times = [shift + t for t in timestamps]
            # uint8 until a batch is gathered: a quarter of the memory of a long episode's float frames
            frames[camera] = decode_video_frames(path, times, dataset.tolerance_s, "pyav", return_uint8=True)
        else:  # stored as images: each row holds its decoded frame
            frames[camera] = torch.stack([dataset.hf_dataset[i][camera] for i in range(start, end)])
        wanted = indices[:, None] + torch.tensor(offsets[camera])[None]
        query[camera] = wanted.clamp(start, end - 1) - start
        padding[f"{camera}_is_pad"] = (wanted < start) | (wanted >= end)
    for first in range(0, len(indices), batch_size):
        rows = slice(first, first + batch_size)
        clips = {camera: _as_float(frames[camera][query[camera][rows]]) for camera in cameras}
        yield indices[rows], {**clips, **{key: value[rows] for key, value in padding.items()}}


@torch.no_grad()
def build_latent_cache(
    policy, dataset_root: str | Path, repo_id: str, batch_size: int = 8, rebuild: bool = False
) -> Path:
    """Encode every index of the dataset at `dataset_root` with `policy`'s VAE; returns the cache file.

    `policy` is a DECOWAM policy built for this dataset without a latent cache. A cache of the
    same key already there is returned as it is, unless `rebuild`.
    """
    config = policy.config
    if config.latent_cache:
        raise ValueError("Build the latent cache with a policy config that does not already use one.")
    key = cache_key(config, dataset_root)
    path = Path(dataset_root) / CACHE_DIR / f"latents-{_key_digest(key)}.safetensors"
    if path.is_file() and not rebuild and stored_key(path) == json.loads(json.dumps(key)):
        return path
    started = time.perf_counter()
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    dataset = LeRobotDataset(repo_id, root=dataset_root, video_backend="pyav")
    offsets = get_delta_indices(resolve_delta_timestamps(config, meta), meta.fps)
    cameras = sorted(config.image_features)
    indices, latents, padding = [], [], []
    for episode in tqdm(range(meta.total_episodes), desc="encode latents", unit="episode"):
        for rows, batch in episode_clips(dataset, cameras, offsets, episode, batch_size):
            video = camera_video(batch, config).to(device=policy.model.device, dtype=policy.model.torch_dtype)
            latents.append(policy.model._encode_video_latents(video).float().cpu())
            padding.append(future_frame_padding(batch, config))
            indices.append(rows)
    # `LatentCache.lookup` reads row i as dataset index i.
    if not torch.equal(torch.cat(indices), torch.arange(meta.total_frames)):
        raise ValueError(f"Dataset {dataset_root}'s episodes do not cover indices 0-{meta.total_frames - 1} in order.")
    path.parent.mkdir(parents=True, exist_ok=True)
    tensors = {"latents": torch.cat(latents).contiguous(), "image_is_pad": torch.cat(padding).contiguous()}
    seconds = f"{time.perf_counter() - started:.0f}"
    save_file(tensors, str(path), metadata={"key": json.dumps(key, sort_keys=True), "seconds": seconds})
    return path


class LatentCache:
    """The cached latents `[N, C, T, h, w]` and frame padding `[N, frames]` of every dataset index."""

    def __init__(self, path: str | Path, config) -> None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(
                f"Latent cache {path} does not exist; build it with `decowam-cache-latents` for this dataset."
            )
        stored = stored_key(path)
        with safe_open(str(path), framework="pt") as handle:
            self.latents = handle.get_tensor("latents")
            self.image_is_pad = handle.get_tensor("image_is_pad")
        expected = cache_key(config, path.parents[2])
        for name in sorted(expected.keys() | KEY_DEFAULTS.keys()):
            theirs, ours = stored.get(name, KEY_DEFAULTS.get(name)), expected.get(name, KEY_DEFAULTS.get(name))
            if theirs != ours:
                raise ValueError(
                    f"Latent cache {path} was built for {name}={theirs!r}, but this policy and dataset "
                    f"have {ours!r}; rebuild it with `decowam-cache-latents`."
                )

    def lookup(self, index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(latents `[B, C, T, h, w]`, frame padding `[B, frames]`) of the dataset indices `index [B]`."""
        index = index.long().cpu()
        if index.numel() and (index.min() < 0 or index.max() >= len(self.latents)):
            raise IndexError(f"Dataset index {int(index.max())} is outside the latent cache's {len(self.latents)}.")
        return self.latents[index], self.image_is_pad[index]
