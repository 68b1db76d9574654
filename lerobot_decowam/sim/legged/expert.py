"""A privileged scripted expert for `LeggedPickPlace`: it reads the true cube, target and base poses.

Script: unstow the arm in joint space while the base squares up behind its docking pose,
dock (`layout.dock` metres behind the cube along x), hover over the cube, descend, close, lift,
carry the cube along the table with the base, lower it 1 cm past its resting height on the
target, open and raise the arm. Arm goals come from `ArmIK` at the start of each
motion and are interpolated in joint space; base commands come from a proportional controller
on the pose error with an acceleration limit.

`pauses=False` drops the script's still segments (the hover over the cube after docking, the
waits before and after closing, around the release and at the end): each motion then follows the
one before at once, so no image of a demonstration is followed by a wait of a length it does not show.

`reach_within` (m) starts the descent when the base is that close to its docking pose, while it
finishes docking: the arm's goal is solved from the base pose at every step, so the TCP meets the
grasp wherever the base is. The base then never stands still with the arm at the hover, a state
that one frame cannot tell from the last moments of the approach.

The expert replans from the true state: the base controller closes the loop on the base pose
throughout, and when the cube is not held after the lift, slips out during the carry, or is
not on the target after the release (a push or a knock), it opens the gripper, raises the arm
and starts over from the cube's pose then, up to `ATTEMPTS` times.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from . import interface
from .ik import ArmIK
from .task import CONTROL_HZ, CUBE_HALF, LIFTED, TABLE_TOP, TCP_SITE, LeggedPickPlace

DT = 1.0 / CONTROL_HZ
HOVER = 0.10  # TCP height above the grasp height before descending (m)
GRASP_HEIGHT = 0.05  # TCP above the table top at the grasp: the fixed jaw's tip then clears the table by ~4 mm
LIFT = 0.10  # how far the cube is lifted before transport (m)
PREDOCK = 0.2  # the base squares up this far behind the docking pose before driving in (m)
DESCENT = 0.8  # seconds from the hover to the grasp
GAIN, YAW_GAIN = 2.0, 2.0  # base proportional gains (1/s)
MAX_SPEED, MAX_YAW_RATE = 0.5, 0.8  # m/s, rad/s
MAX_ACCEL, MAX_YAW_ACCEL = 1.0, 2.0  # m/s^2, rad/s^2
CARRY_SPEED, CARRY_ACCEL = 0.4, 0.5  # gentler while the cube is held: at 0.5 m/s and 1 m/s^2 it slipped out once in 50
ATTEMPTS = 3


def wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def face_yaw(quat_wxyz: np.ndarray) -> float:
    """The yaw of an upright cube folded into [-pi/4, pi/4): a cube looks the same every pi/2."""
    w, _, _, z = quat_wxyz
    return float((2 * np.arctan2(z, w) + np.pi / 4) % (np.pi / 2) - np.pi / 4)


def smoothstep(s: float) -> float:
    return s * s * (3.0 - 2.0 * s)


def down_rotation(yaw: float) -> np.ndarray:
    """(3, 3) gripper frame pointing its fingers down, its closing direction at `yaw` about z."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[0.0, -s, c], [0.0, c, s], [-1.0, 0.0, 0.0]])


class Expert:
    """Scripted demonstrator: iterate `commands()` right after `task.reset_episode`, one command per control step."""

    def __init__(self, task: LeggedPickPlace, pauses: bool = True, reach_within: float | None = None):
        if reach_within is not None and reach_within <= 0:
            raise ValueError(f"reach_within is the base's distance to its dock in metres, > 0; got {reach_within}.")
        self.task = task
        self.pauses = pauses
        self.reach_within = reach_within
        model = task.sim.model._model
        self.ik = ArmIK(model, TCP_SITE, task.arm_qpos_addr, task.arm_dof_addr, task.arm_joint_range)
        self.ik_error = 0.0  # largest IK residual of the episode, for diagnostics
        self.attempts = 0  # how many times the script started, for diagnostics

    def commands(self, dock_offset: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """(14,) project actions until the script ends; each reads the simulation as it is when requested.

        `dock_offset` (world dx, dy, dyaw; `dock_error.DockError.offset`) moves where the base docks;
        the arm still solves its targets from the true base pose.
        """
        self._dock_offset = np.zeros(3) if dock_offset is None else np.asarray(dock_offset, dtype=float)
        self._arm = self.task.arm_qpos()
        self._grip = 1.0
        self._base = np.zeros(3)
        self.ik_error = 0.0
        self.attempts = 0
        for _ in range(ATTEMPTS):
            self.attempts += 1
            if (yield from self._attempt()):
                return
            yield from self._let_go()

    # ── building blocks ─────────────────────────────────────────────────────

    def _command(self) -> np.ndarray:
        action = np.zeros(interface.DIM)
        action[interface.ARM] = self._arm
        action[interface.GRIPPER] = self._grip
        action[interface.BASE] = self._base
        return action

    def _base_command(
        self, goal: np.ndarray | None, max_speed: float = MAX_SPEED, max_accel: float = MAX_ACCEL
    ) -> np.ndarray:
        """Next (vx, vy, wz) body-frame command toward world pose `goal` (x, y, yaw); brake when None."""
        desired = np.zeros(3)
        if goal is not None:
            x, y, yaw = self.task.base_pose_xy_yaw()
            ex, ey = goal[0] - x, goal[1] - y
            c, s = np.cos(yaw), np.sin(yaw)
            v = GAIN * np.array([c * ex + s * ey, -s * ex + c * ey])
            speed = np.linalg.norm(v)
            if speed > max_speed:
                v *= max_speed / speed
            desired[:2] = v
            desired[2] = np.clip(YAW_GAIN * wrap(goal[2] - yaw), -MAX_YAW_RATE, MAX_YAW_RATE)
        limit = np.array([max_accel, max_accel, MAX_YAW_ACCEL]) * DT
        self._base = self._base + np.clip(desired - self._base, -limit, limit)
        return self._base

    def _segment(
        self, seconds: float, arm: np.ndarray | None = None, grip: float | None = None, base: np.ndarray | None = None
    ) -> Iterator[np.ndarray]:
        """Interpolate arm joints and gripper opening to their goals over `seconds` while driving the base.

        A segment with neither goal is a pause; without `pauses` it is skipped.
        """
        if arm is None and grip is None and not self.pauses:
            return
        n = max(1, round(seconds * CONTROL_HZ))
        arm0, grip0 = self._arm.copy(), self._grip
        for k in range(1, n + 1):
            s = smoothstep(k / n)
            if arm is not None:
                self._arm = arm0 + s * (arm - arm0)
            if grip is not None:
                self._grip = grip0 + s * (grip - grip0)
            self._base_command(base)
            yield self._command()

    def _drive(
        self,
        goal: np.ndarray,
        tolerance: float = 0.005,
        timeout: float = 8.0,
        max_speed: float = MAX_SPEED,
        max_accel: float = MAX_ACCEL,
        still: bool = True,
        hold: tuple[np.ndarray, float] | None = None,
    ) -> Iterator[np.ndarray]:
        """Drive the base to `goal` until within `tolerance` (m and rad) and, if `still`, nearly still.

        `hold` (TCP position, yaw) keeps the TCP there while the base moves, solved at every step.
        """
        for _ in range(round(timeout * CONTROL_HZ)):
            pose = self.task.base_pose_xy_yaw()
            error = max(np.linalg.norm(goal[:2] - pose[:2]), abs(wrap(goal[2] - pose[2])))
            if error < tolerance and (not still or np.abs(self.task.base_velocity()).max() < 0.02):
                return
            if hold is not None:
                self._arm = self._solve(*hold)
            self._base_command(goal, max_speed, max_accel)
            yield self._command()

    def _descend_while_docking(self, grasp: np.ndarray, yaw: float, dock: np.ndarray) -> Iterator[np.ndarray]:
        """Lower the TCP to `grasp` over `DESCENT` seconds while the base drives on to `dock`; the arm's
        goal is solved from the base pose at every step, then held there until the base has docked."""
        n = round(DESCENT * CONTROL_HZ)
        arm0 = self._arm.copy()
        for k in range(1, n + 1):
            self._arm = arm0 + smoothstep(k / n) * (self._solve(grasp, yaw) - arm0)
            self._base_command(dock)
            yield self._command()
        yield from self._drive(dock, hold=(grasp, yaw))

    def _solve(self, tcp: np.ndarray, yaw: float, base: np.ndarray | None = None) -> np.ndarray:
        """Arm joints putting the TCP at `tcp` pointing down; `base` overrides the base pose (x, y, yaw)."""
        qpos = self.task.sim.data.qpos.copy()
        if base is not None:
            qpos[self.task.base_qpos_addr] = base
        q, error = self.ik.solve(qpos, tcp, down_rotation(yaw), q_start=self._arm)
        self.ik_error = max(self.ik_error, error)
        return q

    def _tcp(self) -> np.ndarray:
        return self.task.sim.data.site_xpos[self.ik.site].copy()

    # ── the script ──────────────────────────────────────────────────────────

    def _held(self) -> bool:
        return self.task.touches_cube() and self.task.cube_pose()[2] > TABLE_TOP + CUBE_HALF + LIFTED

    def _let_go(self) -> Iterator[np.ndarray]:
        """Open the gripper and raise the TCP 10 cm, braking the base: the start of a new attempt."""
        yield from self._segment(0.3, grip=1.0)
        up = self._tcp() + [0.0, 0.0, HOVER]
        yield from self._segment(0.6, arm=self._solve(up, 0.0))

    def _attempt(self) -> Iterator[np.ndarray]:
        """One pass of the script from the cube's pose now; returns whether the cube ended on the target."""
        task = self.task
        layout = task.layout
        cube_x, cube_y, _ = task.cube_pose()[:3]
        yaw = face_yaw(task.cube_pose()[3:])  # closing direction: the cube face nearest to the robot's heading
        dock = np.array([cube_x - layout.dock, cube_y, 0.0]) + self._dock_offset
        predock = dock - np.array([PREDOCK, 0.0, 0.0])
        grasp = np.array([cube_x, cube_y, TABLE_TOP + GRASP_HEIGHT])
        hover = grasp + np.array([0.0, 0.0, HOVER])

        ready = self._solve(hover, yaw, base=dock)
        yield from self._segment(1.5, arm=ready, base=predock)
        yield from self._drive(predock, tolerance=0.03)
        if self.reach_within is None:
            yield from self._drive(dock)
        else:
            yield from self._drive(dock, tolerance=self.reach_within, still=False)

        cube = task.cube_pose()[:3]  # the true pose now; the plan is where it was
        grasp = np.array([cube[0], cube[1], TABLE_TOP + GRASP_HEIGHT])
        if self.reach_within is not None:
            yield from self._descend_while_docking(grasp, yaw, dock)
        else:
            if self.pauses:  # the arm is at the hover already, up to the base's docking error: a pause
                yield from self._segment(0.8, arm=self._solve(grasp + [0.0, 0.0, HOVER], yaw))
            yield from self._segment(DESCENT, arm=self._solve(grasp, yaw))
        yield from self._segment(0.2)
        yield from self._segment(0.4, grip=0.0)
        yield from self._segment(0.4)
        yield from self._segment(0.8, arm=self._solve(grasp + [0.0, 0.0, LIFT], yaw))
        if not self._held():
            return False

        carry = dock + np.array([0.0, layout.target[1] - cube[1], 0.0])
        for command in self._drive(carry, max_speed=CARRY_SPEED, max_accel=CARRY_ACCEL):
            if not self._held():
                return False
            yield command

        # Place where the held cube, not the TCP, lands on the target, 1 cm below its resting height.
        offset = self._tcp() - task.cube_pose()[:3]
        place = np.array([*layout.target, TABLE_TOP + CUBE_HALF - 0.01]) + offset
        yield from self._segment(1.0, arm=self._solve(place, yaw))
        yield from self._segment(0.2)
        yield from self._segment(0.3, grip=1.0)
        yield from self._segment(0.3)
        yield from self._segment(0.6, arm=self._solve(place + [0.0, 0.0, LIFT], yaw))
        yield from self._segment(0.3)
        return bool(task.stage_conditions()[-1])
