"""The paper's closed-loop measures (Table VII) as predicates on the simulator's state, thresholds as options.

The paper names its measures without defining them. Here each is a predicate on what the
simulator exposes at every control step (`docs/closed_loop_measures.md` has the same text):

- **reach region**: the cube centre between `reach_min` and `reach_max` ahead of the base centre
  along the base's heading, at most `reach_lateral` to either side, and the base's yaw within
  `reach_heading` of the bearing to the cube. The expert docks 0.85-0.88 m behind the cube,
  square to the table, in the middle of it.
- **approach** (the first stage): the base inside the reach region: the mobile base's approach.
- **BD, base docking**: the base *stopped* in the reach region (speed under `stopped_speed`,
  yaw rate under `stopped_yaw_rate`) at some control step before the grasp is reached.
- **WBCM, whole-body coordinated manipulation**: the task succeeds after a docking, and in each
  phase that needs the base held still the base stays within `drift` (m) and `drift_yaw` (rad)
  of its pose at the phase's start: from docking to the grasp (the arm descends, closes and
  lifts) and from the placement to the release. The phase that needs both to move together is
  the transport stage itself (the base carries the held cube), which success includes.
- **BDP and AR** are success under a base or cube perturbation (`perturbation`).
- **docking pose**: where the cube is seen from the base at the docking step (`cube_from_base`),
  recorded per episode as `dock_offset`.
- **first closure**: where the gripper's centre point is, seen from the cube in the base's frame
  (ahead, side, up), at the first control step its opening falls below `closed_opening`, and how
  often it closes (opening past halfway back to fully open in between): a grasp that misses the
  cube and one that closes on it and never lifts it both end before the grasp stage, and tell
  different stories.
- **carry**: from the grasp on, whether and when the hold is first lost (the cube no longer
  touched and lifted: dropped, knocked away, or set down), how long it was held until then, and
  how far the cube moved across the table from where it was grasped while held: a grasp that
  never reaches the transport stage was either lost or held without being carried.

Stages are ordered and cumulative (`progress.StageTracker`); success is the last of them, so
the env's `is_success` and every table agree.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .errors import SimOptionError
from .progress import STAGES, StageTracker

GRASP, PLACEMENT, SUCCESS = STAGES.index("grasp"), STAGES.index("placement"), STAGES.index("success")
# The moments of an episode something can be timed from (`EpisodeMonitor.trigger_step`), in the order
# the expert meets them: the reset, the base's approach, its docking, then the later stages.
TRIGGERS = ("start", STAGES[0], "dock", *STAGES[1:-1])


@dataclass(frozen=True)
class MeasureOptions:
    """Thresholds of the reach region, of a stopped base and of base drift (metres, radians, per second)."""

    reach_min: float = 0.78
    reach_max: float = 0.95
    reach_lateral: float = 0.08
    reach_heading: float = 0.3
    stopped_speed: float = 0.03
    stopped_yaw_rate: float = 0.05
    drift: float = 0.03
    drift_yaw: float = 0.05
    closed_opening: float = 0.5

    def __post_init__(self):
        if not 0 < self.reach_min < self.reach_max:
            raise SimOptionError(
                f"the reach region needs 0 < reach_min < reach_max, got {self.reach_min}, {self.reach_max}."
            )
        for name in ("reach_lateral", "reach_heading", "stopped_speed", "stopped_yaw_rate", "drift", "drift_yaw"):
            if getattr(self, name) <= 0:
                raise SimOptionError(f"{name} must be positive, got {getattr(self, name)}.")
        if not 0 < self.closed_opening < 1:
            raise SimOptionError(f"closed_opening must be between 0 and 1 (open), got {self.closed_opening}.")


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def cube_from_base(base: np.ndarray, cube_xy: np.ndarray) -> tuple[float, float, float]:
    """(ahead, side, heading error) of the cube at world `cube_xy` seen from the base at world (x, y, yaw).

    `ahead` and `side` (m) are along and across the base's heading (side positive to its left);
    the heading error (rad) is the base's yaw minus the bearing to the cube.
    """
    dx, dy = cube_xy[0] - base[0], cube_xy[1] - base[1]
    ahead, side, _ = in_base_frame(base, np.array([dx, dy, 0.0]))
    return ahead, side, wrap(base[2] - np.arctan2(dy, dx))


def in_base_frame(base: np.ndarray, offset: np.ndarray) -> tuple[float, float, float]:
    """A world (dx, dy, dz) `offset` as (ahead, side, up) of the base at world (x, y, yaw) `base`."""
    yaw = base[2]
    ahead = np.cos(yaw) * offset[0] + np.sin(yaw) * offset[1]
    side = -np.sin(yaw) * offset[0] + np.cos(yaw) * offset[1]
    return float(ahead), float(side), float(offset[2])


def in_reach(base: np.ndarray, cube_xy: np.ndarray, options: MeasureOptions) -> bool:
    """Whether the cube at world `cube_xy` is in the reach region of the base at world (x, y, yaw) `base`."""
    ahead, side, heading = cube_from_base(base, cube_xy)
    return bool(
        options.reach_min <= ahead <= options.reach_max
        and abs(side) <= options.reach_lateral
        and abs(heading) <= options.reach_heading
    )


class _Phase:
    """The largest base drift (m, rad) from the base pose at the phase's start."""

    def __init__(self, anchor: np.ndarray):
        self.anchor = anchor.copy()
        self.translation = 0.0
        self.rotation = 0.0

    def update(self, base: np.ndarray) -> None:
        self.translation = max(self.translation, float(np.linalg.norm(base[:2] - self.anchor[:2])))
        self.rotation = max(self.rotation, abs(wrap(base[2] - self.anchor[2])))

    def within(self, options: MeasureOptions) -> bool:
        return self.translation <= options.drift and self.rotation <= options.drift_yaw


class EpisodeMonitor:
    """Stages, docking and static-phase drift of one episode, fed once per control step.

    `update(conditions, base, velocity, cube_xy)`: `conditions` per stage of `STAGES` judged alone
    (the first is `in_reach`), `base` the world (x, y, yaw), `velocity` the body-frame (vx, vy, wz),
    `cube_xy` the cube's world (x, y). Where the base docked is kept as `cube_from_base` at the
    docking step: the arm's reach to the cube starts from there.
    """

    def __init__(self, options: MeasureOptions, control_hz: int):
        self.options = options
        self.control_hz = control_hz
        self.stages = StageTracker()
        self.reset()

    def reset(self) -> None:
        self.stages.reset()
        self.dock_step: int | None = None
        self.dock_offset: tuple[float, float, float] | None = None
        self.phases: dict[str, _Phase] = {}
        self.closures = 0
        self.first_closure: tuple[float, tuple[float, float, float]] | None = None
        self._closed = False
        self.grasp_xy: np.ndarray | None = None  # where the cube was when the grasp stage was reached
        self.hold_lost_step: int | None = None
        self.carried = 0.0

    def update_gripper(self, opening: float, tcp: np.ndarray, cube: np.ndarray, base: np.ndarray) -> None:
        """Feed the gripper's `opening` (1 open, 0 closed) and the world positions of its centre point
        `tcp` and of the cube, after `update` at the same control step."""
        if self._closed:
            # Open again only past halfway back to fully open: a closing command that hovers around
            # `closed_opening` is one closure, not many.
            self._closed = opening <= (1.0 + self.options.closed_opening) / 2
            return
        if opening < self.options.closed_opening:
            self._closed = True
            self.closures += 1
            if self.first_closure is None:
                step = self.stages.steps - 1  # `update` has counted this step already
                self.first_closure = (step / self.control_hz, in_base_frame(base, np.asarray(tcp) - cube))

    def update(self, conditions: Sequence[bool], base: np.ndarray, velocity: np.ndarray, cube_xy: np.ndarray) -> int:
        step = self.stages.steps
        before = self.stages.reached
        reached = self.stages.update(conditions)
        stopped = np.linalg.norm(velocity[:2]) < self.options.stopped_speed
        stopped = stopped and abs(velocity[2]) < self.options.stopped_yaw_rate
        if self.dock_step is None and before <= GRASP and conditions[0] and stopped:
            self.dock_step = step
            self.dock_offset = cube_from_base(base, cube_xy)
            self.phases["grasp"] = _Phase(base)
        if before <= PLACEMENT < reached:
            self.phases["place"] = _Phase(base)
        if before <= GRASP < reached:
            self.grasp_xy = np.array(cube_xy[:2], dtype=float)
        if self.grasp_xy is not None and self.hold_lost_step is None:
            if conditions[GRASP]:  # judged alone: touched and lifted now
                self.carried = max(self.carried, float(np.linalg.norm(np.asarray(cube_xy[:2]) - self.grasp_xy)))
            else:
                self.hold_lost_step = step
        # A phase takes drift until the stage that ends it is reached, that step included.
        if "grasp" in self.phases and before <= GRASP:
            self.phases["grasp"].update(base)
        if "place" in self.phases and before <= SUCCESS:
            self.phases["place"].update(base)
        return reached

    @property
    def success(self) -> bool:
        return self.stages.reached == len(STAGES)

    @property
    def fraction(self) -> float:
        return self.stages.fraction

    def trigger_step(self, trigger: str) -> int | None:
        """The control step `trigger` (one of `TRIGGERS`) happened at, or None while it has not."""
        if trigger == "start":
            return 0
        if trigger == "dock":
            return self.dock_step
        if trigger not in TRIGGERS:
            raise ValueError(f"trigger must be one of {TRIGGERS}, got {trigger!r}.")
        return self.stages.first_step[STAGES.index(trigger)]

    def seconds(self, step: int | None) -> float | None:
        return None if step is None else step / self.control_hz

    def _carry(self, grasp_s: float | None) -> dict | None:
        """The hold from the grasp on (see the module's `carry`); None without a grasp."""
        if grasp_s is None:
            return None
        lost_s = self.seconds(self.hold_lost_step)
        end_s = lost_s if lost_s is not None else self.seconds(self.stages.steps)
        return {"hold_lost_s": lost_s, "held_s": end_s - grasp_s, "carried_m": self.carried}

    def record(self) -> dict:
        """The episode's measures, JSON-ready (times in seconds since the reset)."""
        stage_times = {stage: self.seconds(step) for stage, step in zip(STAGES, self.stages.first_step, strict=True)}
        drift = {name: [phase.translation, phase.rotation] for name, phase in self.phases.items()}
        coordinated = (
            self.success
            and self.dock_step is not None
            and all(name in self.phases and self.phases[name].within(self.options) for name in ("grasp", "place"))
        )
        return {
            "stage_times_s": stage_times,
            "success": self.success,
            "completion_time_s": stage_times["success"],
            "docked": self.dock_step is not None,
            "dock_time_s": self.seconds(self.dock_step),
            "dock_offset": None if self.dock_offset is None else list(self.dock_offset),
            "drift": drift,
            "coordinated": bool(coordinated),
            "closures": self.closures,
            "first_closure_time_s": None if self.first_closure is None else self.first_closure[0],
            "first_closure_tcp_from_cube": None if self.first_closure is None else list(self.first_closure[1]),
            "carry": self._carry(stage_times["grasp"]),
            "measure_options": asdict(self.options),
        }
