"""The project's 14-D action and state interface and robosuite's 10-D BASIC action for the floating Spot.

14-D action: 0-5 absolute arm joint targets (rad), 6 gripper target opening in [0, 1]
(1 open), 7-9 base velocity command (vx, vy, wz) in the body frame (m/s, rad/s), 10-13
padding (ignored). 14-D state: 0-5 arm joint positions, 6 measured gripper opening in
[0, 1], 7-9 measured base velocity (vx, vy, wz) in the body frame, 10-13 zeros, or with
`object_in_state` 10-12 the cube's position in the base frame (m) and 13 zero.

robosuite's 10-D action (JOINT_POSITION arm with absolute input, absolute gripper; see
`task.py`): 0-5 arm joint targets (rad), 6 base vy, 7 base vx, 8 base wz, each in [-1, 1],
9 gripper in [-1, 1] with +1 closed. The base actuators are velocity servos: a command of 1
is `BASE_SPEED` m/s and `YAW_RATE` rad/s.
"""

from __future__ import annotations

import numpy as np

from ...armdog.channels import DIM, OBJECT_STATE, STATE_NAMES, state_names  # noqa: F401  (imports nothing)

CAMERAS = ("head", "wrist")  # the observation's cameras, in the order the dataset lists them
CONTROL_HZ = 30  # the rate commands are applied at: two control steps per 15 Hz policy step
PHYSICS_HZ = 600  # 20 physics steps per control step; robosuite's default 500 Hz does not divide 30 Hz
INSTRUCTION = "pick up the red cube and put it on the green disk"
ROBOSUITE_DIM = 10
ARM = slice(0, 6)
GRIPPER = 6
BASE = slice(7, 10)
# The cube's position in the base frame, where the env's `object_in_state` puts it.
OBJECT = OBJECT_STATE
BASE_SPEED = 1.0  # m/s per unit command (velocity servo on the base slide joints, ctrlrange +-1)
YAW_RATE = 1.5  # rad/s per unit command (velocity servo on the yaw joint, ctrlrange +-1.5)
GRIPPER_OPEN_ANGLE = -1.57  # finger joint angle when fully open; 0 is closed

NAMES = STATE_NAMES  # the converter's channel names


def _vector(x: np.ndarray, dim: int, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (dim,):
        raise ValueError(f"{what} must have shape ({dim},), got {a.shape}.")
    if not np.isfinite(a).all():
        raise ValueError(f"{what} must be finite, got {a.tolist()}.")
    return a


def to_robosuite(action: np.ndarray) -> np.ndarray:
    """(14,) project action -> (10,) robosuite action; base and gripper are clipped to their ranges."""
    a = _vector(action, DIM, "the 14-D action")
    out = np.empty(ROBOSUITE_DIM)
    out[0:6] = a[ARM]
    vx, vy, wz = a[BASE]
    out[6] = np.clip(vy / BASE_SPEED, -1.0, 1.0)
    out[7] = np.clip(vx / BASE_SPEED, -1.0, 1.0)
    out[8] = np.clip(wz / YAW_RATE, -1.0, 1.0)
    out[9] = 1.0 - 2.0 * np.clip(a[GRIPPER], 0.0, 1.0)
    return out


def from_robosuite(action: np.ndarray) -> np.ndarray:
    """(10,) robosuite action -> (14,) project action with zero padding; inverse of `to_robosuite` in range."""
    r = _vector(action, ROBOSUITE_DIM, "the robosuite action")
    out = np.zeros(DIM)
    out[ARM] = r[0:6]
    out[GRIPPER] = (1.0 - r[9]) / 2.0
    out[BASE] = (r[7] * BASE_SPEED, r[6] * BASE_SPEED, r[8] * YAW_RATE)
    return out


def gripper_opening(finger_angle: float) -> float:
    """Measured opening in [0, 1] (1 open) from the finger joint angle (rad, -1.57 open, 0 closed)."""
    return float(np.clip(finger_angle / GRIPPER_OPEN_ANGLE, 0.0, 1.0))


def make_state(arm_qpos: np.ndarray, opening: float, base_velocity: np.ndarray) -> np.ndarray:
    """(14,) float32 state from (6,) arm joints, the gripper opening and (3,) body-frame (vx, vy, wz)."""
    state = np.zeros(DIM, dtype=np.float32)
    state[ARM] = _vector(arm_qpos, 6, "arm_qpos")
    state[GRIPPER] = opening
    state[BASE] = _vector(base_velocity, 3, "base_velocity")
    return state
