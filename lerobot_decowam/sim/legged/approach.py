"""Which starts a base approaches the cube from: the approach and success rates by where the cube starts.

An episode's layout is a function of its seed and variant (`layout.sample_layout`, drawn as
`task.LeggedPickPlace` draws it), so the env's episode records (`seed`, `variant`) give each
episode's start again. The base starts behind the cube and up to `Variant.start_side` to either
side of it, and has to cross that distance (world y, the robot facing +x, its left +y) on its way
to the docking pose. A policy that does not see where the cube is, or does not act on it, docks
from some starts and not from others.
"""

from __future__ import annotations

import numpy as np

from .layout import VARIANTS, sample_layout

SIDE_M = 0.05  # a cube this far or farther across the table from the base's start is to one side
SIDES = ("right", "ahead", "left")


def start_side(record: dict) -> str | None:
    """Where the cube of a recorded episode started across the table from the base: `right` (world
    -y) or `left` (+y) by at least `SIDE_M`, else `ahead`; None for a record without its seed or
    variant (an episode the env did not seed, or an older record)."""
    if record.get("seed") is None or record.get("variant") is None:
        return None
    if record["variant"] not in VARIANTS:
        raise ValueError(f"episode record of seed {record['seed']} has variant {record['variant']!r}; "
                         f"expected one of {sorted(VARIANTS)}.")  # fmt: skip
    layout = sample_layout(np.random.default_rng(record["seed"]), VARIANTS[record["variant"]])
    across = layout.cube[1] - layout.base[1]
    return "left" if across >= SIDE_M else "right" if across <= -SIDE_M else "ahead"


def approach_by_side(records: list[dict]) -> dict[str, dict[str, float | int | None]]:
    """Per start side (`SIDES`): its episodes and the share (%) of them that reached the approach
    stage and that succeeded; None where a side has no episode. Records without a start are left out."""
    by_side: dict[str, list[dict]] = {side: [] for side in SIDES}
    for record in records:
        if (side := start_side(record)) is not None:
            by_side[side].append(record)
    rates = {}
    for side, group in by_side.items():
        approached = [r for r in group if r["stage_times_s"].get("approach") is not None]
        rates[side] = {
            "episodes": len(group),
            "approach_pct": 100.0 * len(approached) / len(group) if group else None,
            "success_pct": 100.0 * sum(bool(r["success"]) for r in group) / len(group) if group else None,
        }
    return rates
