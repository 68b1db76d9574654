"""Collect timestamped stream samples of one episode and write them as an ARMDOG raw HDF5 file (schema version 1).

Independent of the simulator: `EpisodeLog.add` takes one sample of one stream at a time on
one clock, and `write_raw_episode` lays the streams out as `ARMDOG_RAW_SCHEMA.md` specifies
(groups `/camera/<name>`, `/arm`, `/gripper`, `/base`, `/command` and the optional `/object`,
each with its own `t`).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

SCHEMA = "armdog-raw"
SCHEMA_VERSION = 1
NUMERIC_STREAMS = {
    "arm": ("qpos", "qvel", "effort"),
    "gripper": ("position",),
    "base": ("velocity", "pose"),
    "command": ("arm", "gripper", "base_velocity"),
    "object": ("position",),  # optional: the tracked object's position in the base frame
}
REQUIRED_STREAMS = ("arm", "gripper", "base", "command")


@dataclass
class EpisodeLog:
    """Samples per stream (`arm`, `camera/head`, ...): timestamps and named values, in arrival order."""

    samples: dict[str, dict[str, list]] = field(default_factory=lambda: defaultdict(lambda: defaultdict(list)))
    intrinsics: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> (3, 3)
    extrinsics: dict[str, np.ndarray] = field(default_factory=dict)  # camera -> (4, 4) camera to base

    def add(self, stream: str, t: float, **values: np.ndarray | float) -> None:
        """Append one sample of `stream` taken at `t` seconds."""
        group = self.samples[stream]
        group["t"].append(float(t))
        for key, value in values.items():
            group[key].append(np.asarray(value))

    def array(self, stream: str, key: str) -> np.ndarray:
        return np.stack(self.samples[stream][key]) if key != "t" else np.asarray(self.samples[stream]["t"])

    def cameras(self) -> list[str]:
        return sorted(s.split("/", 1)[1] for s in self.samples if s.startswith("camera/"))


def write_raw_episode(
    path: str | Path,
    log: EpisodeLog,
    *,
    instruction: str,
    episode_id: str,
    success: bool,
    robot_type: str,
    sim: bool = True,
) -> Path:
    """Write `log` to `path` (parents created); numeric data as float32, frames as raw uint8 RGB, depth as uint16 mm."""
    path = Path(path)
    missing = [s for s in REQUIRED_STREAMS if s not in log.samples] + ([] if log.cameras() else ["camera/*"])
    if missing:
        raise ValueError(f"the episode log lacks stream(s) {missing}; the schema requires all of them.")
    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f.attrs["schema"] = SCHEMA
        f.attrs["schema_version"] = SCHEMA_VERSION
        f.attrs["instruction"] = instruction
        f.attrs["robot_type"] = robot_type
        f.attrs["episode_id"] = episode_id
        f.attrs["sim"] = bool(sim)
        f.attrs["success"] = bool(success)
        for name in log.cameras():
            group = f.create_group(f"camera/{name}")
            group.create_dataset("t", data=log.array(f"camera/{name}", "t").astype(np.float64))
            frames = log.array(f"camera/{name}", "rgb")
            if frames.dtype != np.uint8 or frames.ndim != 4 or frames.shape[-1] != 3:
                raise ValueError(
                    f"camera {name} frames are {frames.dtype} {frames.shape}; expected uint8 (N, H, W, 3)."
                )
            rgb = group.create_dataset("rgb", data=frames, chunks=(1, *frames.shape[1:]))
            rgb.attrs["encoding"] = "raw"
            rgb.attrs["color_order"] = "rgb"
            if "depth" in log.samples[f"camera/{name}"]:
                depth = log.array(f"camera/{name}", "depth")
                if depth.dtype != np.uint16 or depth.shape != frames.shape[:3]:
                    raise ValueError(
                        f"camera {name} depth is {depth.dtype} {depth.shape}; expected uint16 {frames.shape[:3]}."
                    )
                group.create_dataset("depth", data=depth, chunks=(1, *depth.shape[1:]))
            for key, matrices in (("intrinsics", log.intrinsics), ("extrinsics", log.extrinsics)):
                if name in matrices:
                    group.create_dataset(key, data=np.asarray(matrices[name], dtype=np.float64))
        for stream, keys in NUMERIC_STREAMS.items():
            if stream not in log.samples:
                continue
            group = f.create_group(stream)
            group.create_dataset("t", data=log.array(stream, "t").astype(np.float64))
            for key in keys:
                if key in log.samples[stream]:
                    group.create_dataset(key, data=log.array(stream, key).astype(np.float32))
    return path
