"""Fault detection and repair for one raw stream, with thresholds that decide repair vs quarantine.

`clean_stream` removes samples that cannot be trusted (a repeated timestamp, a frozen sample
that only repeats its predecessor, a non-finite value), then measures every gap between the
samples that remain. Gaps up to the thresholds are repaired later by the aligner
(interpolated for measured signals, held for commands and cameras) and logged; longer ones,
and timestamps that go backwards, raise `Rejected`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .rejection import Rejected


@dataclass(frozen=True)
class Thresholds:
    """Repair and quarantine limits, in seconds unless noted (CLI flags in parentheses)."""

    max_gap_s: float = 0.2  # longest gap that is repaired (--max-gap-s); longer: `dropout`
    gap_factor: float = 2.5  # an interval is a gap when longer than this many median periods (--gap-factor)
    max_nonfinite_s: float = 0.1  # longest NaN/Inf burst that is repaired (--max-nonfinite-s); longer: `non_finite`
    max_staleness_s: float = 0.2  # oldest camera frame allowed at a grid time (--max-staleness-s); older: `dropout`
    min_seconds: float = 1.0  # shortest aligned episode (--min-seconds); shorter: `too_short`
    frozen_check: bool = True  # treat byte-identical consecutive samples of real sensors as repeats (--no-frozen-check)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class Gap:
    """An interval without trusted samples, between the kept samples at `start` and `end`."""

    start: float
    end: float
    kind: str  # "gap", "frozen" or "non_finite"

    @property
    def length(self) -> float:
        return self.end - self.start


@dataclass
class CleanStream:
    """The trusted samples of one stream: `keep` indexes the raw samples, `t` their timestamps."""

    name: str
    t: np.ndarray
    keep: np.ndarray
    period: float
    raw_samples: int
    dropped: dict[str, int]
    gaps: list[Gap] = field(default_factory=list)

    @property
    def rate_hz(self) -> float:
        return 1.0 / self.period


def clean_stream(
    name: str,
    t: np.ndarray,
    values: dict[str, np.ndarray],
    thresholds: Thresholds,
    repeated: np.ndarray | None = None,
) -> CleanStream:
    """Validate and clean one stream's timestamps and values.

    Args:
        name: stream path for messages, e.g. `arm` or `camera/head`.
        t: (N,) float64 timestamps.
        values: datasets of the stream, each (N, ...); checked for non-finite values.
        thresholds: repair limits.
        repeated: (N,) bool marking samples identical to their predecessor (a frozen stream);
            `None` disables the frozen check for this stream.
    """
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise Rejected("non_finite", f"stream /{name} has a non-finite timestamp at sample {i}.")
    d = np.diff(t)
    if (d < 0).any():
        i = int(np.flatnonzero(d < 0)[0])
        raise Rejected(
            "non_monotonic",
            f"timestamps of /{name} go backwards at sample {i + 1}: {t[i + 1]:.6f} s after {t[i]:.6f} s.",
        )
    n = len(t)
    same_t = np.concatenate([[False], d == 0])
    frozen = np.zeros(n, dtype=bool) if repeated is None else (np.asarray(repeated, dtype=bool) & ~same_t)
    bad = np.zeros(n, dtype=bool)
    for arr in values.values():
        bad |= ~np.isfinite(arr.reshape(n, -1)).all(axis=1)
    bad &= ~same_t & ~frozen
    drop = same_t | frozen | bad
    keep = np.flatnonzero(~drop)
    dropped = {"repeated_timestamp": int(same_t.sum()), "frozen": int(frozen.sum()), "non_finite": int(bad.sum())}
    if len(keep) < 2:
        reason = "non_finite" if bad.any() else "dropout"
        raise Rejected(reason, f"stream /{name} has {len(keep)} trusted samples of {n}; at least 2 are needed.")
    tk = t[keep]
    dk = np.diff(tk)
    period = float(np.median(dk))
    stream = CleanStream(name, tk, keep, period, n, dropped)
    for j in np.flatnonzero(dk > thresholds.gap_factor * period):
        between = slice(keep[j] + 1, keep[j + 1])
        kind = "non_finite" if bad[between].any() else "frozen" if frozen[between].any() else "gap"
        gap = Gap(float(tk[j]), float(tk[j + 1]), kind)
        limit = thresholds.max_nonfinite_s if kind == "non_finite" else thresholds.max_gap_s
        if gap.length > limit:
            what = {"non_finite": "a non-finite burst", "frozen": "a frozen run", "gap": "a gap"}[kind]
            raise Rejected(
                "non_finite" if kind == "non_finite" else "dropout",
                f"stream /{name} has {what} of {gap.length:.3f} s from {gap.start:.3f} s to "
                f"{gap.end:.3f} s; the longest repaired is {limit:.3f} s.",
            )
        stream.gaps.append(gap)
    return stream


def frozen_samples(values: dict[str, np.ndarray]) -> np.ndarray:
    """(N,) bool: every dataset of the stream equals its previous sample exactly."""
    arrays = list(values.values())
    n = len(arrays[0])
    same = np.ones(n, dtype=bool)
    same[0] = False
    for arr in arrays:
        flat = arr.reshape(n, -1)
        same[1:] &= (flat[1:] == flat[:-1]).all(axis=1)
    return same
