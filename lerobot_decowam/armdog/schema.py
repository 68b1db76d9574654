"""Strict reader of ARMDOG raw episodes (schema version 1).

`read_episode` validates a whole file against the schema before any data is used: every
group, dataset, shape, dtype and root attribute is checked, and anything the schema does not
name is rejected, never guessed. Numeric streams are loaded (they are small); camera frames
stay in the file and are read lazily through `CameraStream`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from .jpeg import decode_jpeg
from .rejection import Rejected

SCHEMA_NAME = "armdog-raw"
SCHEMA_VERSION = 1
RAW_SUFFIXES = (".hdf5", ".h5")

# group -> {dataset: trailing shape}; every group also holds `t`.
NUMERIC_GROUPS: dict[str, dict[str, tuple[int, ...]]] = {
    "arm": {"qpos": (6,), "qvel": (6,), "effort": (6,)},
    "gripper": {"position": ()},
    "legs": {"qpos": (16,), "qvel": (16,), "effort": (16,)},
    "imu": {"orientation": (4,), "angular_velocity": (3,), "linear_acceleration": (3,)},
    "base": {"velocity": (3,), "pose": (7,)},
    "command": {"arm": (6,), "gripper": (), "base_velocity": (3,)},
    "object": {"position": (3,)},
}
REQUIRED_DATASETS: dict[str, tuple[str, ...]] = {
    "arm": ("qpos", "qvel", "effort"),
    "gripper": ("position",),
    "base": ("velocity",),
    "command": ("arm", "gripper", "base_velocity"),
}
OPTIONAL_GROUP_DATASETS: dict[str, tuple[str, ...]] = {
    "legs": ("qpos", "qvel", "effort"),
    "imu": ("orientation", "angular_velocity", "linear_acceleration"),
    "object": ("position",),
}
CAMERA_DATASETS = {"t", "rgb", "depth", "intrinsics", "extrinsics"}
ROOT_ATTRS = {"schema", "schema_version", "instruction", "robot_type", "episode_id", "sim", "success"}


@dataclass
class NumericStream:
    """One sensor or command group: `t` (N,) float64 and datasets (N, ...) float32."""

    name: str
    t: np.ndarray
    data: dict[str, np.ndarray]


@dataclass
class CameraStream:
    """One camera: timestamps, encoding and lazy access to its frames in the open file."""

    name: str
    t: np.ndarray
    rgb: h5py.Dataset
    encoding: str  # "raw" or "jpeg"
    color_order: str  # "rgb" or "bgr"
    shape: tuple[int, int]  # native (H, W)
    depth: h5py.Dataset | None = None
    intrinsics: list | None = None
    extrinsics: list | None = None


@dataclass
class RawEpisode:
    """A validated raw episode; keep `file` open while camera frames are read."""

    path: Path
    file: h5py.File
    instruction: str
    episode_id: str
    robot_type: str
    attrs: dict
    numeric: dict[str, NumericStream] = field(default_factory=dict)
    cameras: dict[str, CameraStream] = field(default_factory=dict)

    def close(self) -> None:
        self.file.close()

    def layout(self, with_depth: bool) -> dict:
        """What the output features depend on: robot type, cameras and shapes, optional streams."""
        cams = {
            n: list(c.shape) + (["depth"] if with_depth and c.depth is not None else [])
            for n, c in sorted(self.cameras.items())
        }
        optional = sorted(
            [g for g in OPTIONAL_GROUP_DATASETS if g in self.numeric]
            + (["base.pose"] if "pose" in self.numeric["base"].data else [])
        )
        return {"robot_type": self.robot_type, "cameras": cams, "optional": optional}


def find_raw_files(raw_root: Path) -> list[Path]:
    """All `<task_folder>/<episode>.hdf5|.h5` files, sorted by relative path."""
    return sorted(p for p in raw_root.rglob("*") if p.suffix in RAW_SUFFIXES and p.is_file())


def _attr(value):
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _check_dataset(ds: h5py.Dataset, path: str, dtype: np.dtype, shape: tuple[int, ...], n: int | None) -> None:
    if ds.dtype != dtype:
        raise Rejected("schema", f"dataset /{path} has dtype {ds.dtype}; expected {np.dtype(dtype)}.")
    if ds.ndim != 1 + len(shape) or tuple(ds.shape[1:]) != shape:
        expected = ("N",) + shape
        raise Rejected("schema", f"dataset /{path} has shape {ds.shape}; expected {expected}.")
    if n is not None and ds.shape[0] != n:
        raise Rejected("schema", f"dataset /{path} has {ds.shape[0]} samples but its t has {n}.")


def _read_t(group: h5py.Group) -> np.ndarray:
    if "t" not in group:
        raise Rejected("schema", f"group {group.name} has no dataset t.")
    ds = group["t"]
    _check_dataset(ds, f"{group.name.strip('/')}/t", np.dtype(np.float64), (), None)
    if ds.shape[0] < 2:
        raise Rejected("too_short", f"stream {group.name} has {ds.shape[0]} samples; at least 2 are needed.")
    return ds[()]


def _check_root_attrs(f: h5py.File) -> dict:
    attrs = {k: _attr(v) for k, v in f.attrs.items()}
    unknown = sorted(set(attrs) - ROOT_ATTRS)
    if unknown:
        raise Rejected("schema", f"root attribute(s) {unknown} are not in schema version 1.")
    if attrs.get("schema") != SCHEMA_NAME:
        raise Rejected("schema", f"root attribute schema is {attrs.get('schema')!r}; expected {SCHEMA_NAME!r}.")
    version = attrs.get("schema_version")
    if not isinstance(version, int) or isinstance(version, bool) or version != SCHEMA_VERSION:
        raise Rejected("schema", f"root attribute schema_version is {version!r}; expected {SCHEMA_VERSION}.")
    instruction = attrs.get("instruction")
    if not isinstance(instruction, str) or not instruction.strip():
        raise Rejected("schema", "root attribute instruction is missing or empty; expected a non-empty string.")
    for key in ("robot_type", "episode_id"):
        if key in attrs and not isinstance(attrs[key], str):
            raise Rejected("schema", f"root attribute {key} is {type(attrs[key]).__name__}; expected str.")
    for key in ("sim", "success"):
        if key in attrs and not isinstance(attrs[key], bool):
            raise Rejected("schema", f"root attribute {key} is {type(attrs[key]).__name__}; expected bool.")
    return attrs


def _read_numeric(f: h5py.File, name: str) -> NumericStream:
    group = f[name]
    if not isinstance(group, h5py.Group):
        raise Rejected("schema", f"/{name} is a dataset; expected a group.")
    allowed = set(NUMERIC_GROUPS[name]) | {"t"}
    unknown = sorted(set(group) - allowed)
    if unknown:
        raise Rejected("schema", f"group /{name} holds {unknown}, which schema version 1 does not define.")
    required = REQUIRED_DATASETS.get(name, OPTIONAL_GROUP_DATASETS.get(name, ()))
    missing = [k for k in required if k not in group]
    if missing:
        raise Rejected("missing_stream", f"group /{name} lacks dataset(s) {missing}.")
    t = _read_t(group)
    data = {}
    for key, shape in NUMERIC_GROUPS[name].items():
        if key in group:
            _check_dataset(group[key], f"{name}/{key}", np.dtype(np.float32), shape, len(t))
            data[key] = group[key][()]
    return NumericStream(name, t, data)


def _read_camera(f: h5py.File, name: str) -> CameraStream:
    group = f["camera"][name]
    path = f"camera/{name}"
    if not isinstance(group, h5py.Group):
        raise Rejected("schema", f"/{path} is a dataset; expected a group.")
    unknown = sorted(set(group) - CAMERA_DATASETS)
    if unknown:
        raise Rejected("schema", f"group /{path} holds {unknown}, which schema version 1 does not define.")
    if "rgb" not in group:
        raise Rejected("missing_stream", f"camera /{path} has no rgb dataset.")
    t = _read_t(group)
    rgb = group["rgb"]
    encoding = _attr(rgb.attrs.get("encoding", "raw"))
    color_order = _attr(rgb.attrs.get("color_order", "rgb"))
    if encoding not in ("raw", "jpeg"):
        raise Rejected("schema", f"attribute encoding of /{path}/rgb is {encoding!r}; expected 'raw' or 'jpeg'.")
    if color_order not in ("rgb", "bgr"):
        raise Rejected("schema", f"attribute color_order of /{path}/rgb is {color_order!r}; expected 'rgb' or 'bgr'.")
    if encoding == "raw":
        if rgb.ndim != 4 or rgb.shape[-1] != 3:
            raise Rejected("schema", f"dataset /{path}/rgb has shape {rgb.shape}; expected (N, H, W, 3).")
        _check_dataset(rgb, f"{path}/rgb", np.dtype(np.uint8), tuple(rgb.shape[1:]), len(t))
        shape = (int(rgb.shape[1]), int(rgb.shape[2]))
    else:
        if h5py.check_vlen_dtype(rgb.dtype) != np.dtype(np.uint8) or rgb.ndim != 1:
            raise Rejected(
                "schema",
                f"dataset /{path}/rgb with encoding 'jpeg' has dtype {rgb.dtype} and shape "
                f"{rgb.shape}; expected (N,) variable-length uint8.",
            )
        if rgb.shape[0] != len(t):
            raise Rejected("schema", f"dataset /{path}/rgb has {rgb.shape[0]} samples but its t has {len(t)}.")
        shape = decode_jpeg(rgb[0], path, 0).shape[:2]
    depth = None
    if "depth" in group:
        depth = group["depth"]
        _check_dataset(depth, f"{path}/depth", np.dtype(np.uint16), tuple(depth.shape[1:]), len(t))
        if tuple(depth.shape[1:]) != shape:
            raise Rejected(
                "schema", f"dataset /{path}/depth has frames {tuple(depth.shape[1:])}; expected {shape} like its rgb."
            )
    extras = {}
    for key, shp in (("intrinsics", (3, 3)), ("extrinsics", (4, 4))):
        if key in group:
            ds = group[key]
            if ds.dtype != np.float64 or ds.shape != shp:
                raise Rejected("schema", f"dataset /{path}/{key} is {ds.dtype} {ds.shape}; expected float64 {shp}.")
            extras[key] = ds[()].tolist()
    return CameraStream(name, t, rgb, encoding, color_order, shape, depth, **extras)


def read_episode(path: Path) -> RawEpisode:
    """Open and fully validate one raw file; raise `Rejected` on any violation of the schema."""
    try:
        f = h5py.File(path, "r")
    except Exception as exc:  # h5py raises OSError for truncated or non-HDF5 files
        raise Rejected("unreadable", f"cannot open as HDF5 ({type(exc).__name__}: {exc}).") from exc
    try:
        attrs = _check_root_attrs(f)
        known = {"camera", *NUMERIC_GROUPS}
        unknown = sorted(set(f) - known)
        if unknown:
            raise Rejected("schema", f"top-level entries {unknown} are not in schema version 1.")
        for name in REQUIRED_DATASETS:
            if name not in f:
                raise Rejected("missing_stream", f"required group /{name} is missing.")
        if "camera" not in f or not isinstance(f["camera"], h5py.Group) or len(f["camera"]) == 0:
            raise Rejected("missing_stream", "no camera group under /camera; at least one camera rgb is required.")
        episode = RawEpisode(
            path=path,
            file=f,
            instruction=attrs["instruction"].strip(),
            episode_id=attrs.get("episode_id", path.stem),
            robot_type=attrs.get("robot_type", "armdog"),
            attrs=attrs,
        )
        for name in NUMERIC_GROUPS:
            if name in f:
                episode.numeric[name] = _read_numeric(f, name)
        for name in sorted(f["camera"]):
            episode.cameras[name] = _read_camera(f, name)
        return episode
    except Rejected:
        f.close()
        raise
    except Exception as exc:  # a truncated file can open and then fail on any read
        f.close()
        raise Rejected("unreadable", f"read failed ({type(exc).__name__}: {exc}).") from exc


def recording_fingerprint(episode: RawEpisode) -> str:
    """sha256 over every numeric stream's timestamps and values: identical for the same recording.

    It ignores root attributes and file layout, so a copy saved under another name or
    episode id still matches; camera frames are left out because the proprioceptive
    streams already identify a recording and are cheap to hash.
    """
    h = hashlib.sha256()
    for name in sorted(episode.numeric):
        stream = episode.numeric[name]
        h.update(name.encode())
        h.update(np.ascontiguousarray(stream.t).tobytes())
        for key in sorted(stream.data):
            h.update(key.encode())
            h.update(np.ascontiguousarray(stream.data[key]).tobytes())
    for name in sorted(episode.cameras):
        h.update(f"camera/{name}".encode())
        h.update(np.ascontiguousarray(episode.cameras[name].t).tobytes())
    return h.hexdigest()
