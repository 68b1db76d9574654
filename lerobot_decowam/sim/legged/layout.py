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
    cube_x: tuple[float, float] = (-0.2, -0.12)
    cube_y: tuple[float, float] | None = None  # None: anywhere that leaves the transport on the table
    cube_yaw: float = np.pi / 4  # largest |yaw| of the cube
    mirror: bool = True  # transport towards -y as often as towards +y
    dock: tuple[float, float] = (0.85, 0.88)  # base x behind the cube's x when grasping


VARIANTS: dict[str, Variant] = {
    "transport": Variant(transport=(0.6, 1.0), start_back=(0.3, 0.7), start_side=0.4, start_yaw=0.5),
    "short": Variant(transport=(0.15, 0.25), start_back=(0.2, 0.3), start_side=0.15, start_yaw=0.2),
    # The short task from nearly one initial condition (a few centimetres and degrees of spread): it
    # separates learning to act in closed loop from generalizing over layouts.
    "near": Variant(
        transport=(0.19, 0.21),
        start_back=(0.24, 0.26),
        start_side=0.02,
        start_yaw=0.03,
        cube_x=(-0.17, -0.15),
        cube_y=(-0.12, -0.08),
        cube_yaw=np.radians(10),
        mirror=False,
        dock=(0.86, 0.87),
    ),
}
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
    # The draws keep one order for every variant, so a seed's layout never depends on which ranges are fixed.
    distance = rng.uniform(*variant.transport)
    cube_x = rng.uniform(*variant.cube_x)
    cube_y = rng.uniform(*(variant.cube_y or (-0.7, 0.7 - distance)))
    target_y = cube_y + distance
    if rng.random() < 0.5 and variant.mirror:
        cube_y, target_y = -cube_y, -target_y
    cube_yaw = rng.uniform(-variant.cube_yaw, variant.cube_yaw)
    dock = rng.uniform(*variant.dock)
    base_x = cube_x - dock - rng.uniform(*variant.start_back)
    base_y = cube_y + rng.uniform(-variant.start_side, variant.start_side)
    base_yaw = rng.uniform(-variant.start_yaw, variant.start_yaw)
    return Layout(
        base=np.array([base_x, base_y, base_yaw]),
        cube=np.array([cube_x, cube_y, cube_yaw]),
        target=np.array([cube_x, target_y]),
        dock=dock,
    )
