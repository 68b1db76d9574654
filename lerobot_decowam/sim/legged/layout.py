"""Initial conditions of one episode: task variants and the seeded draw of base, cube and target poses.

World frame as in `task`: table centred at the origin, 0.8 m deep in x and 1.8 m long in y;
the robot starts behind its x = -0.4 m edge. Pure numpy, no simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Variant:
    """Sampling ranges of one task variant (metres, radians)."""

    transport: tuple[float, float]  # distance from cube to target along the table
    start_back: tuple[float, float]  # how far behind its docking pose the base starts
    start_side: float  # largest lateral offset of the start from the cube's y
    start_yaw: float  # largest |yaw| at the start


VARIANTS: dict[str, Variant] = {
    "transport": Variant(transport=(0.6, 1.0), start_back=(0.3, 0.7), start_side=0.4, start_yaw=0.5),
    "short": Variant(transport=(0.15, 0.25), start_back=(0.2, 0.3), start_side=0.15, start_yaw=0.2),
}
DOCK_DISTANCE = (0.85, 0.88)  # base x behind the cube's x when grasping, drawn per episode
TABLE_TOP = 0.8  # height of the table top (m)
CUBE_HALF = 0.02  # half the cube's edge: a resting cube's centre is at TABLE_TOP + CUBE_HALF


@dataclass(frozen=True)
class Layout:
    """One episode's initial conditions, all in the world frame."""

    base: np.ndarray  # (3,) x, y, yaw
    cube: np.ndarray  # (3,) x, y, yaw
    target: np.ndarray  # (2,) x, y
    dock: float  # base-to-cube distance along x the expert docks at


def sample_layout(rng: np.random.Generator, variant: Variant) -> Layout:
    """Draw cube, target and base start so that the target stays on the table."""
    distance = rng.uniform(*variant.transport)
    cube_x = rng.uniform(-0.2, -0.12)
    cube_y = rng.uniform(-0.7, 0.7 - distance)
    target_y = cube_y + distance
    if rng.random() < 0.5:
        cube_y, target_y = -cube_y, -target_y
    cube_yaw = rng.uniform(-np.pi / 4, np.pi / 4)
    dock = rng.uniform(*DOCK_DISTANCE)
    base_x = cube_x - dock - rng.uniform(*variant.start_back)
    base_y = cube_y + rng.uniform(-variant.start_side, variant.start_side)
    base_yaw = rng.uniform(-variant.start_yaw, variant.start_yaw)
    return Layout(
        base=np.array([base_x, base_y, base_yaw]),
        cube=np.array([cube_x, cube_y, cube_yaw]),
        target=np.array([cube_x, target_y]),
        dock=dock,
    )
