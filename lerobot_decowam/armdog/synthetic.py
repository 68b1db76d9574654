"""Schema-valid synthetic ARMDOG raw episodes with analytic signals and injectable faults.

Every stream is a closed-form function of time (see `Signals`), so tests can compare the
converter's output with exact values, and every camera frame carries its own index in a
binary strip along its top edge (`decode_frame_index`), so tests can check which frame was
chosen for each grid time even after lossy video coding. A bright square moves with the
arm's first joint (horizontally) and the base's forward velocity (vertically), so a policy
trained on synthetic episodes has something real to learn from the image.

Faults are small dataclasses applied to one stream while the file is written::

    write_synthetic_episode(path, seconds=3, faults=[Dropout("arm", at=1.0, length=0.5)])
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

DEFAULT_RATES: dict[str, float] = {
    "camera": 30.0,
    "arm": 200.0,
    "gripper": 50.0,
    "legs": 200.0,
    "imu": 200.0,
    "base": 50.0,
    "command": 30.0,
}
BASE_COMMAND_RATE = 4.0  # base commands are issued rarely and repeat in between, as on the robot
INDEX_BITS = 10  # frame index strip: 10 bits, each BIT_W pixels wide and BIT_H tall
BIT_W = 4
BIT_H = 4


# ── Faults ──────────────────────────────────────────────────────────────────


@dataclass(frozen=True)
class Dropout:
    """Remove every sample of `stream` in `[at, at + length)` seconds."""

    stream: str
    at: float
    length: float


@dataclass(frozen=True)
class Freeze:
    """Repeat the sample at `at` for `length` seconds while timestamps keep advancing."""

    stream: str
    at: float
    length: float


@dataclass(frozen=True)
class RepeatSample:
    """Write the sample at `at` twice with the same timestamp."""

    stream: str
    at: float


@dataclass(frozen=True)
class Backwards:
    """Move the timestamp of the sample at `at` back by `by` seconds."""

    stream: str
    at: float
    by: float = 0.05


@dataclass(frozen=True)
class NonFinite:
    """Overwrite `stream`'s values in `[at, at + length)` with `value` (NaN or +-Inf)."""

    stream: str
    at: float
    length: float
    value: float = float("nan")


@dataclass(frozen=True)
class Trim:
    """Start `stream` `start` seconds late and stop it `end` seconds early."""

    stream: str
    start: float = 0.0
    end: float = 0.0


Fault = Dropout | Freeze | RepeatSample | Backwards | NonFinite | Trim


# ── Analytic signals ────────────────────────────────────────────────────────


class Signals:
    """Closed-form signals of one synthetic episode; all functions take `t` of shape (N,).

    Amplitudes, frequencies and phases are drawn from `seed`. With `wrap_wrist=True` the
    last arm joint turns continuously and is stored wrapped to [-pi, pi), to exercise
    unwrapping during interpolation.
    """

    def __init__(self, seed: int = 0, wrap_wrist: bool = False):
        rng = np.random.default_rng(seed)
        self.amp = rng.uniform(0.3, 1.0, size=6)
        self.freq = rng.uniform(0.1, 0.4, size=6)
        self.phase = rng.uniform(0, 2 * np.pi, size=6)
        self.base_amp = rng.uniform(0.1, 0.5, size=3)
        self.base_freq = rng.uniform(0.05, 0.2, size=3)
        self.leg_phase = rng.uniform(0, 2 * np.pi, size=16)
        self.wrap_wrist = wrap_wrist
        self.wrist_speed = 2.5  # rad/s when wrapping
        self.command_lead = 0.1  # arm targets lead the measured joints by 100 ms

    def arm_qpos(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        q = self.amp * np.sin(2 * np.pi * self.freq * t + self.phase)
        if self.wrap_wrist:
            q[:, 5] = wrap_angle(self.wrist_speed * t[:, 0] - 3.0)
        return q

    def arm_qvel(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        v = self.amp * 2 * np.pi * self.freq * np.cos(2 * np.pi * self.freq * t + self.phase)
        if self.wrap_wrist:
            v[:, 5] = self.wrist_speed
        return v

    def arm_effort(self, t: np.ndarray) -> np.ndarray:
        return 2.0 * np.cos(self.arm_qpos(t)) + 0.1 * self.arm_qvel(t)

    def gripper(self, t: np.ndarray) -> np.ndarray:
        return 0.5 + 0.5 * np.sin(2 * np.pi * 0.2 * np.asarray(t, dtype=np.float64))

    def base_velocity(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        return self.base_amp * np.sin(2 * np.pi * self.base_freq * t)

    def base_yaw(self, t: np.ndarray) -> np.ndarray:
        a, f = self.base_amp[2], self.base_freq[2]
        return a * (1 - np.cos(2 * np.pi * f * np.asarray(t, dtype=np.float64))) / (2 * np.pi * f)

    def base_pose(self, t: np.ndarray) -> np.ndarray:
        """(N, 7): x, y, z, qx, qy, qz, qw; x and y integrate the velocities (small-yaw approximation)."""
        t = np.asarray(t, dtype=np.float64)
        a, f = self.base_amp[:2, None], self.base_freq[:2, None]
        xy = (a * (1 - np.cos(2 * np.pi * f * t[None])) / (2 * np.pi * f)).T
        yaw = self.base_yaw(t)
        z = np.full_like(t, 0.45)
        quat = yaw_quaternion(yaw)
        return np.column_stack([xy, z, quat])

    def imu_orientation(self, t: np.ndarray) -> np.ndarray:
        return yaw_quaternion(self.base_yaw(t))

    def imu_angular_velocity(self, t: np.ndarray) -> np.ndarray:
        v = self.base_velocity(t)
        return np.column_stack([np.zeros(len(v)), np.zeros(len(v)), v[:, 2]])

    def imu_linear_acceleration(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        acc = self.base_amp * 2 * np.pi * self.base_freq * np.cos(2 * np.pi * self.base_freq * t)
        acc[:, 2] = 9.81
        return acc

    def legs_qpos(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        return 0.2 * np.sin(2 * np.pi * 1.5 * t + self.leg_phase)

    def legs_qvel(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)[:, None]
        return 0.2 * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * t + self.leg_phase)

    def legs_effort(self, t: np.ndarray) -> np.ndarray:
        return 5.0 + self.legs_qpos(t)

    def command_arm(self, t: np.ndarray) -> np.ndarray:
        return self.arm_qpos(np.asarray(t, dtype=np.float64) + self.command_lead)

    def command_gripper(self, t: np.ndarray) -> np.ndarray:
        return self.gripper(np.asarray(t, dtype=np.float64) + self.command_lead)

    def command_base_velocity(self, t: np.ndarray) -> np.ndarray:
        """Issued at `BASE_COMMAND_RATE` and repeated between updates."""
        t = np.asarray(t, dtype=np.float64)
        issued = np.floor(t * BASE_COMMAND_RATE + 1e-9) / BASE_COMMAND_RATE
        return self.base_velocity(issued)


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Map angles to [-pi, pi)."""
    return (np.asarray(x) + np.pi) % (2 * np.pi) - np.pi


def yaw_quaternion(yaw: np.ndarray) -> np.ndarray:
    """(N, 4) xyzw quaternions of rotations about z."""
    yaw = np.asarray(yaw, dtype=np.float64)
    zeros = np.zeros_like(yaw)
    return np.column_stack([zeros, zeros, np.sin(yaw / 2), np.cos(yaw / 2)])


# ── Camera content ─────────────────────────────────────────────────────────


def render_frame(index: int, t: float, signals: Signals, shape: tuple[int, int], camera: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 RGB frame: index strip on top, a bright square following arm and base."""
    h, w = shape
    if w < INDEX_BITS * BIT_W or h < 2 * BIT_H + 4:
        raise ValueError(f"camera_shape must be at least ({2 * BIT_H + 4}, {INDEX_BITS * BIT_W}), got {shape}")
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[..., 0] = np.linspace(20, 60, w, dtype=np.uint8)[None, :]
    img[..., 1] = np.linspace(20, 60, h, dtype=np.uint8)[:, None]
    img[..., 2] = 40 + 30 * camera
    encode_frame_index(img, index)
    q0 = signals.arm_qpos(np.array([t]))[0, 0] / max(signals.amp[0], 1e-6)
    vx = signals.base_velocity(np.array([t]))[0, 0] / max(signals.base_amp[0], 1e-6)
    side = max(4, min(h, w) // 5)
    top_min = 2 * BIT_H
    cx = int(round((0.5 + 0.4 * q0) * (w - side)))
    cy = int(round(top_min + (0.5 + 0.4 * vx) * (h - side - top_min)))
    img[cy : cy + side, cx : cx + side] = (250, 230, 40)
    return img


def encode_frame_index(img: np.ndarray, index: int) -> None:
    """Write `index % 2**INDEX_BITS` as black/white blocks into the image's top strip, in place."""
    value = index % (1 << INDEX_BITS)
    img[: 2 * BIT_H, : INDEX_BITS * BIT_W] = 128
    for bit in range(INDEX_BITS):
        level = 255 if (value >> bit) & 1 else 0
        img[:BIT_H, bit * BIT_W : (bit + 1) * BIT_W] = level


def decode_frame_index(img: np.ndarray) -> int:
    """Read back the index written by `encode_frame_index`; `img` is (H, W, 3) or (3, H, W), uint8 or [0, 1]."""
    arr = np.asarray(img, dtype=np.float64)
    if arr.ndim == 3 and arr.shape[0] == 3 and arr.shape[-1] != 3:
        arr = arr.transpose(1, 2, 0)
    if arr.max() <= 1.0:
        arr = arr * 255.0
    value = 0
    for bit in range(INDEX_BITS):
        block = arr[1 : BIT_H - 1, bit * BIT_W + 1 : (bit + 1) * BIT_W - 1]
        if block.mean() > 128:
            value |= 1 << bit
    return value


# ── Writing ─────────────────────────────────────────────────────────────────


def _timestamps(rate: float, seconds: float, start: float) -> np.ndarray:
    n = int(math.floor(seconds * rate + 1e-9)) + 1
    return start + np.arange(n, dtype=np.float64) / rate


def _apply_faults(name: str, t: np.ndarray, faults: Sequence[Fault]) -> tuple[np.ndarray, np.ndarray]:
    """Return (timestamps, source sample index per written sample) after the time-domain faults."""
    idx = np.arange(len(t))
    t = t.copy()
    for f in faults:
        if f.stream != name:
            continue
        if isinstance(f, Trim):
            keep = (t >= t[0] + f.start - 1e-9) & (t <= t[-1] - f.end + 1e-9)
            t, idx = t[keep], idx[keep]
        elif isinstance(f, Dropout):
            keep = ~((t >= f.at - 1e-9) & (t < f.at + f.length - 1e-9))
            t, idx = t[keep], idx[keep]
        elif isinstance(f, Freeze):
            frozen = (t >= f.at - 1e-9) & (t < f.at + f.length - 1e-9)
            if frozen.any():
                idx[frozen] = idx[np.argmax(frozen)]
        elif isinstance(f, RepeatSample):
            i = int(np.searchsorted(t, f.at - 1e-9))
            t, idx = np.insert(t, i, t[i]), np.insert(idx, i, idx[i])
        elif isinstance(f, Backwards):
            i = int(np.searchsorted(t, f.at - 1e-9))
            t[i] -= f.by
    return t, idx


def _nonfinite_mask(name: str, t: np.ndarray, faults: Sequence[Fault]) -> tuple[np.ndarray, float]:
    mask = np.zeros(len(t), dtype=bool)
    value = float("nan")
    for f in faults:
        if isinstance(f, NonFinite) and f.stream == name:
            mask |= (t >= f.at - 1e-9) & (t < f.at + f.length - 1e-9)
            value = f.value
    return mask, value


def write_synthetic_episode(
    path: str | Path,
    *,
    seconds: float = 3.0,
    seed: int = 0,
    instruction: str = "move the box to the left",
    cameras: Sequence[str] = ("head",),
    camera_shape: tuple[int, int] = (32, 40),
    rates: dict[str, float] | None = None,
    start_offsets: dict[str, float] | None = None,
    faults: Iterable[Fault] = (),
    jpeg: bool = False,
    bgr: bool = False,
    depth: bool = False,
    legs: bool = False,
    imu: bool = False,
    base_pose: bool = False,
    wrap_wrist: bool = False,
    sim: bool = True,
    episode_id: str | None = None,
    schema_version: int = 1,
    omit: Sequence[str] = (),
    dtype_overrides: dict[str, np.dtype] | None = None,
    extra_datasets: dict[str, np.ndarray] | None = None,
) -> Signals:
    """Write one raw episode following ARMDOG raw schema version 1 and return its `Signals`.

    Stream names for `rates`, `start_offsets` and faults: `camera` (rates, offsets: all
    cameras) or `camera/<name>` (faults, offsets), `arm`, `gripper`, `legs`, `imu`, `base`,
    `command`. `omit` removes datasets or groups by path (e.g. `"gripper"`, `"arm/qvel"`);
    `dtype_overrides` stores a dataset with another dtype; `extra_datasets` adds datasets by
    path. The last three and `schema_version` exist to produce schema-violating files.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    faults = list(faults)
    rates = {**DEFAULT_RATES, **(rates or {})}
    offsets = start_offsets or {}
    dtype_overrides = dtype_overrides or {}
    sig = Signals(seed, wrap_wrist=wrap_wrist)

    def clock(name: str, rate_key: str) -> tuple[np.ndarray, np.ndarray]:
        start = offsets.get(name, offsets.get(rate_key, 0.0))
        return _apply_faults(name, _timestamps(rates[rate_key], seconds - start, start), faults)

    def put(group: h5py.Group, key: str, values: np.ndarray, dtype: np.dtype, stream: str, t: np.ndarray) -> None:
        full = f"{group.name.strip('/')}/{key}"
        if full in omit:
            return
        values = np.asarray(values, dtype=np.float64)
        mask, bad = _nonfinite_mask(stream, t, faults)
        if mask.any() and key != "t":
            values = values.copy()
            values[mask] = bad
        group.create_dataset(key, data=values.astype(dtype_overrides.get(full, dtype)))

    with h5py.File(path, "w") as f:
        f.attrs["schema"] = "armdog-raw"
        f.attrs["schema_version"] = schema_version
        f.attrs["instruction"] = instruction
        f.attrs["robot_type"] = "armdog"
        f.attrs["sim"] = sim
        f.attrs["success"] = True
        if episode_id is not None:
            f.attrs["episode_id"] = episode_id

        def group(name: str) -> h5py.Group | None:
            return None if name in omit else f.require_group(name)

        for c, cam in enumerate(cameras):
            name = f"camera/{cam}"
            g = group(name)
            if g is None:
                continue
            t, src = clock(name, "camera")
            t_src = _timestamps(
                rates["camera"],
                seconds - offsets.get(name, offsets.get("camera", 0.0)),
                offsets.get(name, offsets.get("camera", 0.0)),
            )
            put(g, "t", t, np.float64, name, t)
            frames = (render_frame(int(i), float(t_src[i]), sig, camera_shape, c) for i in src)
            if f"{name}/rgb" not in omit:
                if jpeg:
                    import cv2

                    ds = g.create_dataset("rgb", shape=(len(src),), dtype=h5py.vlen_dtype(np.uint8))
                    for i, fr in enumerate(frames):  # one frame at a time: long episodes stay small in memory
                        ds[i] = np.frombuffer(
                            cv2.imencode(".jpg", fr if bgr else fr[..., ::-1])[1].tobytes(), dtype=np.uint8
                        )
                    ds.attrs["encoding"] = "jpeg"
                else:
                    dtype = dtype_overrides.get(f"{name}/rgb", np.uint8)
                    ds = g.create_dataset(
                        "rgb",
                        shape=(len(src), *camera_shape, 3),
                        dtype=dtype,
                        chunks=(1, *camera_shape, 3) if len(src) else None,
                    )
                    for i, fr in enumerate(frames):
                        ds[i] = fr[..., ::-1] if bgr else fr
                    ds.attrs["encoding"] = "raw"
                ds.attrs["color_order"] = "bgr" if bgr else "rgb"
            if depth:
                d = np.stack([(500 + 10 * int(i) + np.zeros(camera_shape)) for i in src]).astype(np.uint16)
                g.create_dataset("depth", data=d)
            g.create_dataset(
                "intrinsics", data=np.array([[40.0, 0, camera_shape[1] / 2], [0, 40.0, camera_shape[0] / 2], [0, 0, 1]])
            )
            g.create_dataset("extrinsics", data=np.eye(4))

        streams: list[tuple[str, dict[str, callable]]] = [
            ("arm", {"qpos": sig.arm_qpos, "qvel": sig.arm_qvel, "effort": sig.arm_effort}),
            ("gripper", {"position": sig.gripper}),
            ("base", {"velocity": sig.base_velocity, **({"pose": sig.base_pose} if base_pose else {})}),
            (
                "command",
                {"arm": sig.command_arm, "gripper": sig.command_gripper, "base_velocity": sig.command_base_velocity},
            ),
        ]
        if legs:
            streams.append(("legs", {"qpos": sig.legs_qpos, "qvel": sig.legs_qvel, "effort": sig.legs_effort}))
        if imu:
            streams.append(
                (
                    "imu",
                    {
                        "orientation": sig.imu_orientation,
                        "angular_velocity": sig.imu_angular_velocity,
                        "linear_acceleration": sig.imu_linear_acceleration,
                    },
                )
            )
        for name, fns in streams:
            g = group(name)
            if g is None:
                continue
            t, src = clock(name, name)
            start = offsets.get(name, 0.0)
            t_src = _timestamps(rates[name], seconds - start, start)
            put(g, "t", t, np.float64, name, t)
            for key, fn in fns.items():
                put(g, key, fn(t_src[src]), np.float32, name, t)

        for full, data in (extra_datasets or {}).items():
            f.create_dataset(full, data=data)
    return sig


def truncate_file(path: str | Path, keep_fraction: float = 0.5) -> None:
    """Cut a file to a fraction of its size, as an interrupted copy would."""
    size = os.path.getsize(path)
    with open(path, "r+b") as fh:
        fh.truncate(int(size * keep_fraction))


def write_synthetic_corpus(
    raw_root: str | Path,
    tasks: dict[str, tuple[str, int]],
    *,
    seconds: float = 4.0,
    seed: int = 0,
    **episode_kwargs,
) -> list[Path]:
    """Write `{task_folder: (instruction, n_episodes)}` episodes under `raw_root`; return their paths.

    Seeds differ per episode, so no two episodes are duplicates.
    """
    paths = []
    k = 0
    for folder, (instruction, n) in sorted(tasks.items()):
        for i in range(n):
            p = Path(raw_root) / folder / f"episode_{i:04d}.hdf5"
            write_synthetic_episode(
                p, seconds=seconds, seed=seed * 100003 + k, instruction=instruction, **episode_kwargs
            )
            paths.append(p)
            k += 1
    return paths
