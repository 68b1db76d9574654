"""Seeded perturbations for the robustness measures: the base displaced (BDP) or the cube taken away (AR).

A perturbation starts `delay_s` after its trigger: the episode's start (`stage="start"`), the
first arrival of a stage, or the base's docking (`stage="dock"`: stopped in the reach region, as
`measures.EpisodeMonitor` defines it). Its size and direction are drawn from a generator seeded by the
episode seed alone (a stream apart from the layout's), so every model meets the same
perturbation at the same seed, though not at the same moment if it reaches the stage later.

- `kind="base"`: the base is pushed `distance` metres in a seeded direction and turned by
  `yaw` radians (seeded sign), spread evenly over `duration_s`, as a shove would be; the arm
  moves with it and a held cube stays in the gripper only if its grip holds.
- `kind="cube"`: the cube is taken from wherever it is (the gripper, usually) and put back on
  the table `distance` metres from where it started, in a seeded direction along the table,
  at a seeded yaw: progress is undone and the policy must grasp it again.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from .errors import SimOptionError
from .measures import TRIGGERS

if TYPE_CHECKING:  # the simulator itself: this module stays numpy-only for the env's config
    from .measures import EpisodeMonitor
    from .task import LeggedPickPlace

KINDS = ("none", "base", "cube")
DEFAULT_TRIGGER = {"none": "start", "base": "approach", "cube": "transport"}  # where `stage` is not given
STREAM = 7_2025  # the generator stream of perturbations: np.random.default_rng([seed, STREAM])


@dataclass(frozen=True)
class PerturbationOptions:
    """`kind` none | base | cube; `stage` one of `measures.TRIGGERS`; sizes in metres and radians."""

    kind: str = "none"
    stage: str | None = None  # default: approach for a base push, transport for the cube
    delay_s: float = 0.5
    distance: float = 0.1
    yaw: float = 0.15
    duration_s: float = 0.4

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SimOptionError(f"perturbation kind must be one of {KINDS}, got {self.kind!r}.")
        if self.stage is None:
            object.__setattr__(self, "stage", DEFAULT_TRIGGER[self.kind])  # frozen: set once, here
        if self.stage not in TRIGGERS:
            raise SimOptionError(f"perturbation stage must be one of {TRIGGERS}, got {self.stage!r}.")
        for name in ("delay_s", "distance", "yaw", "duration_s"):
            if getattr(self, name) < 0:
                raise SimOptionError(f"perturbation {name} must not be negative, got {getattr(self, name)}.")


class Perturbation:
    """One episode's perturbation: `due(...)` says what to apply before each control step."""

    def __init__(self, options: PerturbationOptions, control_hz: int):
        self.options = options
        self.control_hz = control_hz
        self.reset(0)

    def reset(self, seed: int) -> None:
        rng = np.random.default_rng([seed, STREAM])
        angle = rng.uniform(0.0, 2 * np.pi)
        self.direction = np.array([np.cos(angle), np.sin(angle)])
        self.turn = float(self.options.yaw * rng.choice([-1.0, 1.0]))
        self.along_table = float(rng.choice([-1.0, 1.0]))  # the cube's side of its start, along y
        self.cube_yaw = float(rng.uniform(-np.pi / 4, np.pi / 4))
        self.start_step: int | None = None
        self.steps_applied = 0

    @property
    def active(self) -> bool:
        return self.options.kind != "none"

    def _steps(self, seconds: float) -> int:
        return round(seconds * self.control_hz)

    def arm(self, monitor: EpisodeMonitor) -> None:
        """Start the clock once `monitor`, fed every control step so far, has seen the trigger."""
        if not self.active or self.start_step is not None:
            return
        triggered = monitor.trigger_step(self.options.stage)
        if triggered is not None:
            self.start_step = triggered + self._steps(self.options.delay_s)

    def base_increment(self, step: int) -> np.ndarray | None:
        """World (dx, dy, dyaw) to add to the base pose before control step `step`, if any."""
        if self.options.kind != "base" or self.start_step is None or step < self.start_step:
            return None
        n = max(1, self._steps(self.options.duration_s))
        if self.steps_applied >= n:
            return None
        self.steps_applied += 1
        return np.array([*(self.options.distance * self.direction), self.turn]) / n

    def cube_pose(self, step: int, start_xy: np.ndarray) -> np.ndarray | None:
        """World (x, y, yaw) to put the cube at before control step `step`, once."""
        if self.options.kind != "cube" or self.start_step is None or step < self.start_step or self.steps_applied:
            return None
        self.steps_applied = 1
        return np.array([start_xy[0], start_xy[1] + self.along_table * self.options.distance, self.cube_yaw])

    def apply(self, task: LeggedPickPlace, step: int) -> None:
        """Apply to `task` what is due before control step `step`."""
        delta = self.base_increment(step)
        if delta is not None:
            task.displace_base(delta)
        cube = self.cube_pose(step, task.layout.cube[:2])
        if cube is not None:
            task.place_cube(*cube)

    def record(self) -> dict:
        applied = self.steps_applied > 0
        return {
            **asdict(self.options),
            "applied_at_s": self.start_step / self.control_hz if applied else None,
            "base_displacement": [*(self.options.distance * self.direction), self.turn]
            if applied and self.options.kind == "base"
            else None,
        }
