"""How much of its base's docking error the arm makes up when the gripper first closes.

A base that docks off its docking pose leaves the cube elsewhere in the arm's reach. An arm that
reaches for the cube still closes the gripper on it; an arm that replays one reach closes it as
far off the cube as the base docked off. Over a model's episodes that docked and first closed
the gripper near the cube, the least-squares slope of the closure's offset from the cube (the
gripper's centre seen from the cube in the base's frame) on the cube's offset from the docked
base is 0 for the first arm and -1 for the second, along each axis: `1 + slope` is the share of
the docking error the arm made up. Both offsets come from the env's episode records
(`dock_offset`, `first_closure_tcp_from_cube`).
"""

from __future__ import annotations

import numpy as np

# A first closure this far across the table from the cube, or nearer, was meant for the cube.
MEANT_FOR_CUBE_M = 0.08
# Below this spread of docking offsets along an axis (m, standard deviation) there is no docking
# error to make up, and the slope is noise.
MIN_SPREAD_M = 0.002
AXES = ("ahead", "side")


def reach_points(records: list[dict]) -> np.ndarray:
    """(N, 5) rows (dock ahead, dock side, closure ahead, closure side, closure above), m, one per
    episode that docked and first closed within `MEANT_FOR_CUBE_M` of the cube across the table."""
    rows = []
    for record in records:
        dock, closure = record.get("dock_offset"), record.get("first_closure_tcp_from_cube")
        if dock and closure and np.hypot(closure[0], closure[1]) <= MEANT_FOR_CUBE_M:
            rows.append([dock[0], dock[1], *closure])
    return np.array(rows, dtype=float).reshape(-1, 5)


def made_up(records: list[dict]) -> dict[str, float | int | None]:
    """The share (%) of the docking error, ahead and to the side, that the arm made up at the first
    closure (`1 + slope`; None with fewer than 3 episodes or a spread under `MIN_SPREAD_M`), and
    the number of episodes it is fitted on."""
    points = reach_points(records)
    shares: dict[str, float | int | None] = {"episodes": len(points)}
    for axis, name in enumerate(AXES):
        dock, closure = points[:, axis], points[:, 2 + axis]
        if len(points) < 3 or dock.std() < MIN_SPREAD_M:
            shares[f"{name}_pct"] = None
            continue
        slope = np.polyfit(dock, closure, 1)[0]
        shares[f"{name}_pct"] = float(100.0 * (1.0 + slope))
    return shares
