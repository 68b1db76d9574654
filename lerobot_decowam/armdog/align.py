"""Alignment of multi-rate streams onto one uniform time grid.

Conventions: measured signals are linearly interpolated between the trusted samples around
each grid time (joint angles unwrapped first, quaternions sign-aligned then normalised);
commands and camera frames are held: the latest sample at or before the grid time, never a
later one. `HOLD_TOLERANCE_S` absorbs float rounding when a sample lies exactly on a grid time.
"""

from __future__ import annotations

import math

import numpy as np

from .faults import Gap

HOLD_TOLERANCE_S = 1e-9


def make_grid(start: float, end: float, fps: float) -> np.ndarray:
    """(K,) float64 grid times `start + k / fps` for every k with grid time <= `end`."""
    if end < start:
        return np.zeros(0)
    k = int(math.floor((end - start) * fps + 1e-6))
    return start + np.arange(k + 1, dtype=np.float64) / fps


def interp_linear(t: np.ndarray, x: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Linear interpolation of (N, ...) samples at (K,) grid times inside [t[0], t[-1]]."""
    flat = np.asarray(x, dtype=np.float64).reshape(len(t), -1)
    out = np.empty((len(grid), flat.shape[1]))
    for c in range(flat.shape[1]):
        out[:, c] = np.interp(grid, t, flat[:, c])
    return out.reshape((len(grid),) + np.shape(x)[1:])


def interp_angles(t: np.ndarray, q: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Interpolate (N, J) joint angles across +-pi wraps.

    Channels whose raw values stay inside [-pi, pi] are wrapped back into that range;
    channels stored unwrapped (multi-turn) stay unwrapped.
    """
    q = np.asarray(q, dtype=np.float64)
    out = interp_linear(t, np.unwrap(q, axis=0), grid)
    wrapped = (q.min(axis=0) >= -np.pi) & (q.max(axis=0) <= np.pi)
    out[:, wrapped] = (out[:, wrapped] + np.pi) % (2 * np.pi) - np.pi
    return out


def interp_quaternions(t: np.ndarray, q: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Interpolate (N, 4) quaternions component-wise on the shorter arc, then normalise."""
    q = np.array(q, dtype=np.float64)
    for i in range(1, len(q)):  # q and -q are the same rotation; keep neighbours on one hemisphere
        if np.dot(q[i], q[i - 1]) < 0:
            q[i] = -q[i]
    out = interp_linear(t, q, grid)
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    return out / np.maximum(norm, 1e-12)


def hold_indices(t: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(K,) index of the latest sample at or before each grid time; -1 where there is none."""
    return np.searchsorted(t, grid + HOLD_TOLERANCE_S, side="right") - 1


def interpolation_error(t: np.ndarray, grid: np.ndarray) -> float:
    """Largest distance in seconds from a grid time to its nearest trusted sample."""
    if len(grid) == 0:
        return 0.0
    right = np.clip(np.searchsorted(t, grid), 0, len(t) - 1)
    left = np.clip(right - 1, 0, len(t) - 1)
    return float(np.minimum(np.abs(grid - t[left]), np.abs(t[right] - grid)).max())


def frames_in_gaps(grid: np.ndarray, gaps: list[Gap]) -> int:
    """Number of grid times strictly inside a repaired gap: values the repair produced."""
    count = 0
    for gap in gaps:
        count += int(((grid > gap.start + HOLD_TOLERANCE_S) & (grid < gap.end - HOLD_TOLERANCE_S)).sum())
    return count
