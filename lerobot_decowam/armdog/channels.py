"""ARMDOG's 14 state and action channels by name; imports nothing, so the simulator shares it with the converter.

0-5 arm joints, 6 gripper opening, 7-9 base velocity (vx, vy, wz) in the body frame, 10-13
padding. With the object's position in the state (the converter's `--object-in-state`, the
simulator's `object_in_state`), 10-12 carry it in the base frame and are named for it.
"""

from __future__ import annotations

STATE_NAMES = (
    [f"arm_{i}" for i in range(6)] + ["gripper", "base_vx", "base_vy", "base_wz"] + [f"pad_{i}" for i in range(4)]
)
DIM = len(STATE_NAMES)
OBJECT_STATE = slice(10, 13)
OBJECT_STATE_NAMES = ["object_x", "object_y", "object_z"]


def state_names(object_in_state: bool = False) -> list[str]:
    """The 14 state channels' names; with the object's position in `OBJECT_STATE`, those say so."""
    names = list(STATE_NAMES)
    if object_in_state:
        names[OBJECT_STATE] = OBJECT_STATE_NAMES
    return names
