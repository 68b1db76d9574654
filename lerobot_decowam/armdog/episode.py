"""Conversion of one raw episode: validate, clean, align and write it as a one-episode dataset.

`convert_episode` either returns the episode's integrity record (also saved next to the part
dataset as `RECORD_NAME`, which marks the part as complete) or raises `Rejected`.
"""

from __future__ import annotations

import json
import shutil
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..hashing import file_sha256
from .align import (
    frames_in_gaps,
    hold_indices,
    interp_angles,
    interp_linear,
    interp_quaternions,
    interpolation_error,
    make_grid,
)
from .faults import CleanStream, Thresholds, clean_stream, frozen_samples
from .frames import FrameReader, repeated_frames
from .rejection import Rejected
from .schema import RawEpisode, read_episode
from .writer import (
    DIM,
    EXTRA_FEATURES,
    OBJECT_STATE,
    VideoOptions,
    build_features,
    create_part,
    depth_key,
    extra_keys,
    image_key,
    plain_table_embedding,
)

RECORD_NAME = "armdog_record.json"
FROZEN_CHECKED = ("arm", "legs", "imu")  # multi-channel noisy sensors; grippers and base estimates may sit still
QUATERNION_DATASETS = {("imu", "orientation")}
ANGLE_DATASETS = {("arm", "qpos"), ("legs", "qpos")}


@dataclass(frozen=True)
class EpisodeOptions:
    """Everything that decides how an episode is converted; identical across workers and resumes."""

    repo_id: str
    fps: int = 15
    layout: dict | None = None  # the dataset's layout; an episode with another one is rejected
    image_size: tuple[int, int] | None = None
    depth: bool = False
    object_in_state: bool = False  # the tracked object's position in state channels 10-12
    thresholds: Thresholds = field(default_factory=Thresholds)
    video: VideoOptions = field(default_factory=VideoOptions)


def _check_layout(episode: RawEpisode, options: EpisodeOptions) -> dict:
    layout = episode.layout(options.depth)
    target = options.layout
    if target is None or layout == target:
        return layout
    for cam in target["cameras"]:
        if cam not in layout["cameras"]:
            raise Rejected("missing_stream", f"camera {cam!r} of the dataset layout is missing.")
    for name in target["optional"]:
        if name not in layout["optional"]:
            raise Rejected("missing_stream", f"stream {name!r} of the dataset layout is missing.")
    if layout["robot_type"] != target["robot_type"]:
        raise Rejected("schema", f"robot_type is {layout['robot_type']!r}; the dataset's is {target['robot_type']!r}.")
    raise Rejected(
        "schema",
        f"streams {layout} differ from the dataset layout {target}; convert such episodes "
        f"into a separate dataset or pass --image-size to unify camera sizes.",
    )


def _clean_all(episode: RawEpisode, layout: dict, thresholds: Thresholds) -> dict[str, CleanStream]:
    real = not episode.attrs.get("sim", False)  # rendered frames and ideal sim sensors repeat legitimately
    cleaned = {}
    for name, stream in episode.numeric.items():
        repeated = frozen_samples(stream.data) if thresholds.frozen_check and real and name in FROZEN_CHECKED else None
        cleaned[name] = clean_stream(name, stream.t, stream.data, thresholds, repeated)
    for name in layout["cameras"]:
        cam = episode.cameras[name]
        repeated = repeated_frames(cam) if thresholds.frozen_check and real else None
        cleaned[f"camera/{name}"] = clean_stream(f"camera/{name}", cam.t, {}, thresholds, repeated)
    return cleaned


def _aligned(
    episode: RawEpisode, cleaned: dict[str, CleanStream], grid: np.ndarray, stream: str, dataset: str
) -> np.ndarray:
    c = cleaned[stream]
    x = episode.numeric[stream].data[dataset][c.keep]
    if stream == "command":
        return x[hold_indices(c.t, grid)].astype(np.float64)
    if (stream, dataset) in ANGLE_DATASETS:
        return interp_angles(c.t, x, grid)
    if (stream, dataset) in QUATERNION_DATASETS:
        return interp_quaternions(c.t, x, grid)
    if (stream, dataset) == ("base", "pose"):
        return np.concatenate([interp_linear(c.t, x[:, :3], grid), interp_quaternions(c.t, x[:, 3:], grid)], axis=1)
    return interp_linear(c.t, x, grid)


def align_episode(episode: RawEpisode, options: EpisodeOptions) -> tuple[np.ndarray, dict, dict, dict]:
    """Clean and align every stream of a validated episode.

    Returns (grid (K,), per-feature arrays (K, D) float32, camera frame indices {camera: (K,)},
    per-stream statistics for the integrity record).
    """
    layout = _check_layout(episode, options)
    th = options.thresholds
    cleaned = _clean_all(episode, layout, th)
    start = max(c.t[0] for c in cleaned.values())
    end = min(c.t[-1] for c in cleaned.values())
    grid = make_grid(start, end, options.fps)
    duration = len(grid) / options.fps
    if duration < th.min_seconds:
        raise Rejected(
            "too_short",
            f"the streams overlap for {max(end - start, 0):.3f} s, {len(grid)} frames at "
            f"{options.fps} fps; at least {th.min_seconds:.3f} s are needed.",
        )

    arrays: dict[str, np.ndarray] = {}
    k = len(grid)
    state = np.zeros((k, DIM))
    state[:, 0:6] = _aligned(episode, cleaned, grid, "arm", "qpos")
    state[:, 6] = _aligned(episode, cleaned, grid, "gripper", "position")
    state[:, 7:10] = _aligned(episode, cleaned, grid, "base", "velocity")
    if options.object_in_state:
        if "object" not in cleaned:
            raise Rejected(
                "missing_stream",
                "--object-in-state puts /object/position into state channels 10-12, "
                "but the episode has no /object group.",
            )
        state[:, OBJECT_STATE] = _aligned(episode, cleaned, grid, "object", "position")
    action = np.zeros((k, DIM))
    action[:, 0:6] = _aligned(episode, cleaned, grid, "command", "arm")
    action[:, 6] = _aligned(episode, cleaned, grid, "command", "gripper")
    action[:, 7:10] = _aligned(episode, cleaned, grid, "command", "base_velocity")
    arrays["observation.state"] = state.astype(np.float32)
    arrays["action"] = action.astype(np.float32)
    for key in extra_keys(layout):
        stream, dataset, _ = EXTRA_FEATURES[key]
        arrays[key] = _aligned(episode, cleaned, grid, stream, dataset).astype(np.float32)

    frame_idx: dict[str, np.ndarray] = {}
    stats: dict[str, dict] = {}
    staleness: dict[str, float] = {}
    first = min(float(episode.numeric[n].t[0]) for n in episode.numeric)
    last = max(float(episode.numeric[n].t[-1]) for n in episode.numeric)
    for name, c in cleaned.items():
        if name.startswith("camera/") or name == "command":
            held = hold_indices(c.t, grid)
            error = float((grid - c.t[held]).max())
            if name.startswith("camera/"):
                cam = name.split("/", 1)[1]
                if error > th.max_staleness_s + 1e-9:
                    worst = float(grid[np.argmax(grid - c.t[held])])
                    raise Rejected(
                        "dropout",
                        f"camera /{name} shows a frame {error:.3f} s old at {worst:.3f} s; "
                        f"the oldest allowed is {th.max_staleness_s:.3f} s.",
                    )
                frame_idx[cam] = c.keep[held]
                staleness[cam] = error
        else:
            error = interpolation_error(c.t, grid)
        stats[name] = {
            "rate_hz": round(c.rate_hz, 6),
            "samples": c.raw_samples,
            "samples_dropped": sum(c.dropped.values()),
            "dropped_by_cause": c.dropped,
            "frames_repaired": frames_in_gaps(grid, c.gaps),
            "repairs": [{"start_s": g.start, "end_s": g.end, "kind": g.kind} for g in c.gaps],
            "start_s": float(c.t[0]),
            "end_s": float(c.t[-1]),
            "max_alignment_error_s": error,
        }
    for cam in layout["cameras"]:
        first = min(first, float(episode.cameras[cam].t[0]))
        last = max(last, float(episode.cameras[cam].t[-1]))
    timing = {
        "grid_start_s": float(grid[0]),
        "grid_end_s": float(grid[-1]),
        "trimmed_start_s": float(start - first),
        "trimmed_end_s": float(last - end),
        "max_camera_staleness_s": staleness,
    }
    return grid, arrays, frame_idx, {"streams": stats, **timing}


class _Hasher(threading.Thread):
    """sha256 of a file computed beside the conversion (hashlib releases the GIL on large blocks)."""

    def __init__(self, path: Path):
        super().__init__(daemon=True)
        self.path = path
        self.digest: str | None = None
        self.error: OSError | None = None

    def run(self) -> None:
        try:
            self.digest = file_sha256(self.path)
        except OSError as exc:
            self.error = exc

    def result(self) -> str:
        self.join()
        if self.error is not None:
            raise Rejected("unreadable", f"cannot read the file ({self.error}).")
        return self.digest


def task_folder(source: str) -> str:
    """The task folder of a source path relative to the raw root ("" for a file directly in it)."""
    parts = Path(source).parts
    return parts[0] if len(parts) > 1 else ""


def convert_episode(path: Path, source: str, part_root: Path, options: EpisodeOptions, fingerprint: str) -> dict:
    """Convert one raw file into a one-episode LeRobotDataset at `part_root` and return its record.

    `source` is the path relative to the raw root. Any partial output is removed when the
    episode is rejected or the conversion fails. The file is hashed in a background thread
    while the episode is written.
    """
    hasher = _Hasher(path)
    hasher.start()
    episode = read_episode(path)
    try:
        grid, arrays, frame_idx, stats = align_episode(episode, options)
        layout = options.layout or episode.layout(options.depth)
        features = build_features(layout, options.image_size, options.object_in_state)
        readers = {cam: FrameReader(episode.cameras[cam], options.image_size) for cam in layout["cameras"]}
        depth_readers = {
            cam: FrameReader(episode.cameras[cam], options.image_size, depth=True)
            for cam, spec in layout["cameras"].items()
            if "depth" in spec
        }
        if part_root.exists():
            shutil.rmtree(part_root)
        dataset = create_part(
            part_root, options.repo_id, options.fps, features, layout["robot_type"], options.video, len(grid)
        )
        try:
            for k in range(len(grid)):
                frame = {key: arrays[key][k] for key in arrays}
                for cam, reader in readers.items():
                    frame[image_key(cam)] = reader.get(int(frame_idx[cam][k]))
                for cam, reader in depth_readers.items():
                    frame[depth_key(cam)] = reader.get(int(frame_idx[cam][k]))
                frame["task"] = episode.instruction
                dataset.add_frame(frame)
            with plain_table_embedding():
                dataset.save_episode()
        finally:
            dataset.finalize()
    except BaseException:
        if part_root.exists():
            shutil.rmtree(part_root, ignore_errors=True)
        raise
    finally:
        episode.close()

    try:
        sha256 = hasher.result()
    except Rejected:
        shutil.rmtree(part_root, ignore_errors=True)
        raise
    record = {
        "episode_index": None,  # assigned when parts are merged, in source order
        "source": source,
        "sha256": sha256,
        "fingerprint": fingerprint,
        "episode_id": episode.episode_id,
        "task_folder": task_folder(source),
        "instruction": episode.instruction,
        "frames": int(len(grid)),
        "duration_s": len(grid) / options.fps,
        "attributes": {k: v for k, v in episode.attrs.items() if k in ("robot_type", "sim", "success", "episode_id")},
        "cameras": {
            cam: {
                "encoding": c.encoding,
                "color_order": c.color_order,
                "native_shape": list(c.shape),
                "intrinsics": c.intrinsics,
                "extrinsics": c.extrinsics,
            }
            for cam, c in episode.cameras.items()
        },
        **stats,
    }
    (part_root / RECORD_NAME).write_text(json.dumps(record, indent=1))
    return record
