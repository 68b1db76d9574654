"""End-effector waypoint schedules of the scripted ALOHA expert, for gym_aloha's mocap tasks.

Script (the classic ALOHA one, 400 steps at 50 Hz): each arm's mocap target moves piecewise
linearly between timed waypoints (position, orientation, normalized gripper opening).

- `transfer_cube`: the right arm opens over the cube, descends, closes and carries it to the
  meeting point in front of the robot; the left arm, rolled 90 degrees, comes in from the left,
  closes on the cube, the right gripper opens and both arms back away, the left one holding it.
- `insertion`: the left arm grasps the socket and the right arm the peg, both lift them to the
  meeting point and push them together along x until the peg touches the socket's pin.

Positions are world-frame metres, quaternions (w, x, y, z), grippers 0 closed and 1 open.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPISODE_STEPS = 400  # control steps per episode (8 s at 50 Hz), the length of `--env.type=aloha` episodes
TILT = 60.0  # pitch of the grasping grippers about the world y axis (degrees, negative for the right arm)

CUBE_MEET = np.array([0.0, 0.5, 0.25])  # where the cube changes hands (m)
CUBE_HOVER = 0.08  # right gripper above the cube centre before descending (m)
CUBE_GRASP = -0.015  # right gripper relative to the cube centre at the grasp (m)
LEFT_START, LEFT_REACH = -0.1, 0.02  # left gripper along x from the meeting point: approach, grasp (m)
LEFT_DROP = -0.02  # left gripper below the meeting point (m)
RIGHT_START, RIGHT_AWAY = 0.05, 0.1  # right gripper along x from the meeting point: arrival, retreat (m)

PEG_MEET = np.array([0.0, 0.5, 0.15])  # where the peg meets the socket (m)
PART_HOVER = 0.08  # grippers above the peg and socket centres before descending (m)
PART_GRASP = -0.03  # grippers relative to the peg and socket centres at the grasp (m)
MEET_APPROACH = 0.1  # each part's distance along x from the meeting point before insertion (m)
MEET_INSERT = 0.04  # each part's distance along x from the meeting point at the end (m): 0.05 falls short
RIGHT_LIFT = 0.015  # the peg rides this much higher than the socket (m), centring it on the socket's hole:
# it sags in the joint replay's grasp; 0.013-0.017 all succeeded on seeds 0-49, 0.009 and 0.021 did not always


@dataclass(frozen=True)
class Waypoint:
    """Mocap target of one arm at control step `step`."""

    step: int
    xyz: np.ndarray  # (3,) m
    quat: np.ndarray  # (4,) w, x, y, z
    gripper: float  # 0 closed, 1 open


def axis_angle(axis: tuple[float, float, float], degrees: float) -> np.ndarray:
    """(4,) unit quaternion of a rotation by `degrees` about the unit vector `axis`."""
    half = np.deg2rad(degrees) / 2.0
    return np.concatenate([[np.cos(half)], np.sin(half) * np.asarray(axis, dtype=float)])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(4,) Hamilton product `a * b` of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def interpolate(waypoints: list[Waypoint], steps: int = EPISODE_STEPS) -> np.ndarray:
    """(steps, 8) mocap commands [xyz, quat, gripper] at steps 0..steps-1, linear between waypoints.

    Quaternions are interpolated componentwise and renormalized.
    """
    times = np.array([w.step for w in waypoints], dtype=float)
    values = np.stack([np.concatenate([w.xyz, w.quat, [w.gripper]]) for w in waypoints])
    t = np.arange(steps, dtype=float)
    out = np.stack([np.interp(t, times, values[:, k]) for k in range(values.shape[1])], axis=1)
    out[:, 3:7] /= np.linalg.norm(out[:, 3:7], axis=1, keepdims=True)
    return out


def transfer_cube(cube_xyz: np.ndarray, left: Waypoint, right: Waypoint) -> tuple[list[Waypoint], list[Waypoint]]:
    """Left and right schedules that hand the cube at `cube_xyz` (m) over; `left`/`right` are the start poses."""
    pick = quat_mul(right.quat, axis_angle((0.0, 1.0, 0.0), -TILT))
    rolled = axis_angle((1.0, 0.0, 0.0), 90.0)
    upright = np.array([1.0, 0.0, 0.0, 0.0])
    approach = CUBE_MEET + [LEFT_START, 0.0, LEFT_DROP]
    reach = CUBE_MEET + [LEFT_REACH, 0.0, LEFT_DROP]
    left_plan = [
        left,
        Waypoint(100, approach, rolled, 1.0),  # approach the meeting point, open
        Waypoint(260, reach, rolled, 1.0),  # move in around the cube
        Waypoint(310, reach, rolled, 0.0),  # close on it
        Waypoint(360, approach, upright, 0.0),  # carry it back to the left
        Waypoint(EPISODE_STEPS, approach, upright, 0.0),  # hold
    ]
    grasp = cube_xyz + [0.0, 0.0, CUBE_GRASP]
    away = CUBE_MEET + [RIGHT_AWAY, 0.0, 0.0]
    right_plan = [
        right,
        Waypoint(90, cube_xyz + [0.0, 0.0, CUBE_HOVER], pick, 1.0),  # above the cube, open
        Waypoint(130, grasp, pick, 1.0),  # descend
        Waypoint(170, grasp, pick, 0.0),  # close
        Waypoint(200, CUBE_MEET + [RIGHT_START, 0.0, 0.0], pick, 0.0),  # lift towards the meeting point
        Waypoint(220, CUBE_MEET, pick, 0.0),  # arrive
        Waypoint(310, CUBE_MEET, pick, 1.0),  # open once the left gripper holds the cube
        Waypoint(360, away, pick, 1.0),  # retreat to the right
        Waypoint(EPISODE_STEPS, away, pick, 1.0),  # hold
    ]
    return left_plan, right_plan


def insertion(
    peg_xyz: np.ndarray, socket_xyz: np.ndarray, left: Waypoint, right: Waypoint
) -> tuple[list[Waypoint], list[Waypoint]]:
    """Left (socket) and right (peg) schedules for parts at `socket_xyz` and `peg_xyz` (m)."""
    plans = []
    for part, side, tilt, lift, start in (
        (socket_xyz, -1.0, TILT, 0.0, left),
        (peg_xyz, 1.0, -TILT, RIGHT_LIFT, right),
    ):
        quat = quat_mul(start.quat, axis_angle((0.0, 1.0, 0.0), tilt))
        grasp = part + [0.0, 0.0, PART_GRASP]
        inserted = PEG_MEET + [side * MEET_INSERT, 0.0, lift]
        plans.append(
            [
                start,
                Waypoint(120, part + [0.0, 0.0, PART_HOVER], quat, 1.0),  # above the part, open
                Waypoint(170, grasp, quat, 1.0),  # descend
                Waypoint(220, grasp, quat, 0.0),  # close
                Waypoint(285, PEG_MEET + [side * MEET_APPROACH, 0.0, lift], quat, 0.0),  # lift to the meeting line
                Waypoint(340, inserted, quat, 0.0),  # push the parts together
                Waypoint(EPISODE_STEPS, inserted, quat, 0.0),  # hold
            ]
        )
    return plans[0], plans[1]
