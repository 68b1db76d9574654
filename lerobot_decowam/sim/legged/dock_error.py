"""Demonstrations that grasp from an imperfect dock: the expert stops its base off the docking pose.

The scripted expert docks within 5 mm and 0.005 rad of its docking pose, so every demonstrated
grasp starts from the same base pose relative to the cube. Trained policies dock 1-3 cm to the
side and 0.01-0.04 rad off the bearing, and they grasp only when they docked within about 1 cm:
none of their demonstrations shows the arm reaching for a cube from anywhere else. With a
`DockError`, the expert docks at a seeded offset from its docking pose (uniform within the
bounds, in the world frame the layout is written in: x toward the cube, y across, yaw) and then
grasps as always, solving its arm targets from the true base pose, so the recording shows the arm
making up for the base. The base command, the arm and every other step stay the expert's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import SimOptionError


@dataclass(frozen=True)
class DockError:
    """Largest docking offsets drawn, and the share of episodes that get one."""

    ahead: float = 0.02  # m, toward the cube (positive) or away from it
    side: float = 0.03  # m, across the approach
    yaw: float = 0.04  # rad, off the docking heading
    fraction: float = 1.0  # of episodes, chosen by a seeded draw

    def __post_init__(self) -> None:
        if min(self.ahead, self.side, self.yaw) < 0:
            raise SimOptionError(
                f"docking error bounds must be non-negative, got ahead={self.ahead}, side={self.side}, yaw={self.yaw}."
            )
        if not 0.0 <= self.fraction <= 1.0:
            raise SimOptionError(f"the docking error fraction must lie in [0, 1], got {self.fraction}.")

    def offset(self, seed: int) -> np.ndarray | None:
        """World (dx, dy, dyaw) the episode of `seed` docks at, or None if it docks as the expert does."""
        rng = np.random.default_rng([seed, 0xD0C])
        if rng.random() >= self.fraction:
            return None
        bounds = np.array([self.ahead, self.side, self.yaw])
        return rng.uniform(-1.0, 1.0, size=3) * bounds
