"""Mobile pick-and-place for robosuite's `SpotWithArmFloating`: carry a cube along a long table to a disk.

World frame: the table (0.8 m deep in x, 1.8 m long in y, top at z = 0.8 m) is centred at the
origin; the robot starts behind it (x < -0.8 m) facing roughly +x. The cube (4 cm, fixed size)
starts near the robot-side edge; a visual-only green disk (no collisions) marks the target,
0.6-1.0 m along the table in the `transport` variant, 0.15-0.25 m in `short`.

Success (`is_success`): the cube rests on the table (its centre at most 1 cm above its resting
height) with its centre within `TARGET_RADIUS` of the disk centre in x-y, and no gripper geom
touches it.

All randomness of an episode (base start pose, cube pose, target) is drawn from one
generator seeded by `reset_episode(seed)`; robot initialization noise is off and nothing is
resampled by robosuite, so an episode is a deterministic function of its seed and commands.
"""

from __future__ import annotations

try:
    import robosuite.macros as macros
except ModuleNotFoundError as exc:  # an ImportError, so that LeRobot's env factory does not reword it
    raise ImportError(
        "The armdog_sim simulator needs robosuite: pip install --no-deps robosuite==1.5.2 "
        "(its metadata pins numpy<2 through mink, which robosuite does not import) and pip install numba."
    ) from exc
from collections.abc import Callable

import numpy as np
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.lift import Lift
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import TableArena
from robosuite.models.grippers import register_gripper
from robosuite.models.grippers.bd_gripper import BDGripper
from robosuite.models.objects import BoxObject
from robosuite.models.tasks import ManipulationTask
from robosuite.utils.mjcf_utils import array_to_string, find_elements, new_element, new_geom, new_site

from . import interface
from .layout import CUBE_HALF, TABLE_TOP, VARIANTS, Layout, sample_layout
from .measures import EpisodeMonitor, MeasureOptions, in_base_frame, in_reach
from .progress import STAGES
from .rendering import attach_context, render_rgb, render_rgbd

CONTROL_HZ = interface.CONTROL_HZ  # 20 physics steps of 1/600 s each
PHYSICS_DT = 1.0 / interface.PHYSICS_HZ
TABLE_SIZE = (0.8, 1.8, 0.05)  # depth (x), length (y), thickness; the layout ranges in `layout` assume it
TARGET_RADIUS = 0.05
# The cube raised this far above its resting height while touched counts as held (`stage_conditions`).
LIFTED = 0.01
DEFAULT_MEASURES = MeasureOptions()
BASE_HEIGHT = 0.7  # height of the base body; fixed because the legs are frozen
INSTRUCTION = interface.INSTRUCTION
CAMERAS = interface.CAMERAS

BASE_BODY = "leg0_body"
BASE_JOINTS = ("leg0_joint_mobile_side", "leg0_joint_mobile_forward", "leg0_joint_mobile_yaw")  # world x, y, yaw
GRIPPER_BODY = "gripper0_right_stator"
FINGER_JOINT = "gripper0_right_arm_f1x"
TCP_SITE = "armdog_tcp"
# Grasp centre in the gripper (stator) frame, between the fixed jaw (z < -0.036) and the closing finger:
# 12 mm clear of a cube face, so that tracking errors and the cube's yaw do not land the jaw on the cube.
TCP_OFFSET = (0.19, 0.0, -0.004)
# Cameras as (position, look-at point) in their body's frame. The head camera sits on a short mast
# beside the arm's shoulder (a camera on the body itself is below the table top and behind the arm)
# and looks about 40 degrees down at the grasp area; the wrist camera sits beside the gripper and
# looks along the fingers just past their tips.
HEAD_CAMERA = ((0.3, -0.2, 0.55), (0.8, 0.0, 0.05))
# MuJoCo cameras look along -z with +y up in the image; the pinhole convention of the intrinsics
# (OpenCV) looks along +z with +y down, so extrinsics flip the camera's y and z axes.
MUJOCO_TO_OPENCV = np.diag([1.0, -1.0, -1.0])
WRIST_CAMERA = ((0.12, 0.07, 0.0), (0.28, 0.0, -0.004))


@register_gripper
class AbsoluteBDGripper(BDGripper):
    """Spot's gripper driven by an absolute command in [-1, 1] (-1 open, +1 closed) instead of a rate."""

    def format_action(self, action: np.ndarray) -> np.ndarray:
        self.current_action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self.current_action


def controller_config() -> dict:
    """BASIC composite config with an absolute JOINT_POSITION arm (kp 150, critically damped)."""
    config = load_composite_controller_config(controller="BASIC", robot="SpotWithArmFloating")
    arm = config["body_parts"]["right"]
    gripper = arm["gripper"]
    arm.clear()
    arm.update(
        type="JOINT_POSITION",
        input_type="absolute",
        input_max=1,
        input_min=-1,
        output_max=0.5,
        output_min=-0.5,
        kp=150,
        damping_ratio=1,
        impedance_mode="fixed",
        kp_limits=[0, 300],
        damping_ratio_limits=[0, 10],
        qpos_limits=None,
        interpolation=None,
        ramp_ratio=0.2,
        gripper=gripper,
    )
    for part in ("left", "torso", "head", "legs"):  # parts this robot does not have
        config["body_parts"].pop(part, None)
    return config


def _yaw_quat_wxyz(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _camera(name: str, pos, look_at, up, fovy: float):
    """A MuJoCo camera element at `pos` looking at `look_at` with image-up near `up` (parent body frame)."""
    pos = np.asarray(pos, dtype=np.float64)
    z = pos - np.asarray(look_at, dtype=np.float64)  # MuJoCo cameras look along their -z axis
    z /= np.linalg.norm(z)
    y = np.asarray(up, dtype=np.float64) - np.dot(up, z) * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    xyaxes = array_to_string(np.concatenate([x, y]).round(6))
    return new_element("camera", name=name, pos=array_to_string(pos), xyaxes=xyaxes, fovy=str(fovy))


class LeggedPickPlace(Lift):
    """The robosuite task; step it with 14-D actions through `apply`, read it through the sensor methods.

    Args:
        variant: key of `VARIANTS`.
        camera_size: (height, width) of both cameras; `None` disables rendering.
    """

    def __init__(self, variant: str = "transport", camera_size: tuple[int, int] | None = (96, 128)):
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {sorted(VARIANTS)}, got {variant!r}.")
        self.variant_name = variant
        self.variant = VARIANTS[variant]
        self.camera_size = camera_size
        self._rng = np.random.default_rng(0)
        self.layout: Layout | None = None
        # Called after every physics step (1 / `interface.PHYSICS_HZ` s) of `apply`: a recorder
        # that samples sensors between control steps (`native_rates`).
        self.physics_step_hook: Callable[[], None] | None = None
        # robosuite reads the physics step from this module-level setting when it builds the world and controllers.
        macros.SIMULATION_TIMESTEP = PHYSICS_DT
        super().__init__(
            robots="SpotWithArmFloating",
            controller_configs=controller_config(),
            gripper_types="AbsoluteBDGripper",
            table_full_size=TABLE_SIZE,
            initialization_noise=None,
            use_camera_obs=False,
            use_object_obs=False,
            has_renderer=False,
            has_offscreen_renderer=camera_size is not None,
            control_freq=CONTROL_HZ,
            horizon=10**9,
            ignore_done=True,
            hard_reset=False,
            reward_shaping=False,
        )

    # ── model ───────────────────────────────────────────────────────────────

    def _load_model(self) -> None:
        ManipulationEnv._load_model(self)  # loads the robot; the arena and objects below replace Lift's
        robot_model = self.robots[0].robot_model
        robot_model.set_base_xpos([0.0, 0.0, 0.0])  # base joint positions are then world coordinates
        arena = TableArena(table_full_size=TABLE_SIZE, table_offset=(0.0, 0.0, TABLE_TOP))
        arena.set_origin([0, 0, 0])
        arena.worldbody.append(
            new_geom(
                name="target",
                type="cylinder",
                size=[TARGET_RADIUS, 0.001],
                pos=[0.0, 0.0, TABLE_TOP + 0.001],
                group=1,
                rgba=[0.1, 0.8, 0.2, 1.0],
                contype=0,
                conaffinity=0,
            )
        )
        self.cube = BoxObject(name="cube", size=[CUBE_HALF] * 3, rgba=[0.9, 0.1, 0.1, 1.0], friction=[1.0, 0.005, 1e-4])
        self.model = ManipulationTask(mujoco_arena=arena, mujoco_robots=[robot_model], mujoco_objects=self.cube)
        self._edit_robot_xml()

    def _edit_robot_xml(self) -> None:
        """Friction-free base joints, two cameras and the grasp-centre site, before the model compiles."""
        root = self.model.worldbody
        for name in BASE_JOINTS:
            # The stock friction loss (250) against a velocity gain of 1000 ignores commands below ~0.25.
            find_elements(root, tags="joint", attribs={"name": name}, return_first=True).set("frictionloss", "0")
        base = find_elements(root, tags="body", attribs={"name": BASE_BODY}, return_first=True)
        base.append(_camera("head", HEAD_CAMERA[0], HEAD_CAMERA[1], up=(0, 0, 1), fovy=60))
        gripper = find_elements(root, tags="body", attribs={"name": GRIPPER_BODY}, return_first=True)
        gripper.append(_camera("wrist", WRIST_CAMERA[0], WRIST_CAMERA[1], up=(0, 0, 1), fovy=80))
        gripper.append(new_site(name=TCP_SITE, pos=TCP_OFFSET, size=[0.005], rgba=[0, 0, 0, 0]))

    def _setup_references(self) -> None:
        super()._setup_references()
        m = self.sim.model
        self.base_qpos_addr = np.array([m.get_joint_qpos_addr(j) for j in BASE_JOINTS])
        self.base_dof_addr = np.array([m.get_joint_qvel_addr(j) for j in BASE_JOINTS])
        arm_joints = self.robots[0].robot_joints
        self.arm_qpos_addr = np.array([m.get_joint_qpos_addr(j) for j in arm_joints])
        self.arm_dof_addr = np.array([m.get_joint_qvel_addr(j) for j in arm_joints])
        self.arm_joint_range = np.array([m.jnt_range[m.joint_name2id(j)] for j in arm_joints])
        self._finger_qpos = m.get_joint_qpos_addr(FINGER_JOINT)
        self._tcp_site = m.site_name2id(TCP_SITE)
        self._cube_qpos = m.get_joint_qpos_addr(self.cube.joints[0])
        self._target_geom = m.geom_name2id("target")
        self._gripper_bodies = {i for i in range(m.nbody) if m.body_id2name(i).startswith("gripper0_")}

    # ── episodes ────────────────────────────────────────────────────────────

    def reset_episode(self, seed: int | None = None) -> None:
        """Start an episode; with `seed`, its layout is a function of the seed alone."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.reset()

    def _reset_internal(self) -> None:
        if self.has_offscreen_renderer and self.sim._render_context_offscreen is None:
            attach_context(self.sim, self.render_gpu_device_id)
        # The base controller records its reference heading during the robot reset: make it see yaw 0.
        self.sim.forward()
        ManipulationEnv._reset_internal(self)  # Lift's version would resample the cube with robosuite's rng
        layout = sample_layout(self._rng, self.variant)
        qpos = self.sim.data.qpos
        qpos[self.base_qpos_addr] = layout.base
        start, _ = self._cube_qpos
        qpos[start : start + 7] = np.concatenate(
            [[*layout.cube[:2], TABLE_TOP + CUBE_HALF], _yaw_quat_wxyz(layout.cube[2])]
        )
        self.sim.data.qvel[:] = 0.0
        self.sim.model.geom_pos[self._target_geom] = [*layout.target, TABLE_TOP + 0.001]
        self.layout = layout
        self._start_distance = float(np.linalg.norm(layout.cube[:2] - layout.target))
        self.sim.forward()

    def _update_observables(self, force: bool = False) -> None:
        # robosuite calls this after each physics step of `step` (and with `force` at a reset).
        super()._update_observables(force)
        if not force and self.physics_step_hook is not None:
            self.physics_step_hook()

    def apply(self, action: np.ndarray) -> None:
        """One control step (1 / `CONTROL_HZ` s) with a (14,) project action."""
        self.step(interface.to_robosuite(action))

    def reward(self, action: np.ndarray | None = None) -> float:
        return float(self.is_success())

    def _check_success(self) -> bool:
        return self.is_success()

    # ── sensors ─────────────────────────────────────────────────────────────

    @property
    def time(self) -> float:
        """Seconds since the reset on the control clock: exactly (control steps taken) / `CONTROL_HZ`."""
        return self.timestep / CONTROL_HZ

    def arm_qpos(self) -> np.ndarray:
        return self.sim.data.qpos[self.arm_qpos_addr].copy()

    def arm_qvel(self) -> np.ndarray:
        return self.sim.data.qvel[self.arm_dof_addr].copy()

    def arm_effort(self) -> np.ndarray:
        """(6,) actuator torques at the arm joints (N m)."""
        return self.sim.data.qfrc_actuator[self.arm_dof_addr].copy()

    def gripper_opening(self) -> float:
        return interface.gripper_opening(self.sim.data.qpos[self._finger_qpos])

    def tcp_position(self) -> np.ndarray:
        """(3,) world position of the gripper's centre point, between the fingertips."""
        return self.sim.data.site_xpos[self._tcp_site].copy()

    def base_pose_xy_yaw(self) -> np.ndarray:
        return self.sim.data.qpos[self.base_qpos_addr].copy()

    def base_velocity(self) -> np.ndarray:
        """(3,) measured (vx, vy, wz) in the body frame."""
        wx, wy, wz = self.sim.data.qvel[self.base_dof_addr]
        yaw = self.sim.data.qpos[self.base_qpos_addr[2]]
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([c * wx + s * wy, -s * wx + c * wy, wz])

    def base_pose(self) -> np.ndarray:
        """(7,) x, y, z, qx, qy, qz, qw of the base in the world (odometry) frame."""
        x, y, yaw = self.base_pose_xy_yaw()
        return np.array([x, y, BASE_HEIGHT, 0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])

    def state(self) -> np.ndarray:
        """(14,) float32 project state."""
        return interface.make_state(self.arm_qpos(), self.gripper_opening(), self.base_velocity())

    def cube_in_base(self) -> np.ndarray:
        """(3,) the cube's position in the base frame (`base_pose`'s origin, x ahead, y left), metres."""
        base = self.base_pose_xy_yaw()
        return np.array(in_base_frame(base, self.cube_pose()[:3] - np.array([base[0], base[1], BASE_HEIGHT])))

    def cube_pose(self) -> np.ndarray:
        """(7,) cube position and wxyz quaternion."""
        start, _ = self._cube_qpos
        return self.sim.data.qpos[start : start + 7].copy()

    def camera_image(self, camera: str) -> np.ndarray:
        """(H, W, 3) uint8 image of `camera` ("head" or "wrist")."""
        return render_rgb(self.sim, self._checked_camera(camera), *self.camera_size)

    def camera_rgbd(self, camera: str) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 image and (H, W) uint16 depth in millimetres of `camera`, from one render."""
        return render_rgbd(self.sim, self._checked_camera(camera), *self.camera_size)

    def camera_extrinsics(self, camera: str) -> np.ndarray | None:
        """(4, 4) camera-to-base transform, OpenCV camera axes, of a camera fixed to the base; else `None`.

        The base frame is the one `base_pose` gives in the world. The wrist camera moves with the
        arm, so it has no fixed camera-to-base transform and gets `None`.
        """
        m, d = self.sim.model, self.sim.data
        cam = m.camera_name2id(self._checked_camera(camera))
        base = m.body_name2id(BASE_BODY)
        if m.cam_bodyid[cam] != base:
            return None
        world_to_base = d.body_xmat[base].reshape(3, 3).T
        transform = np.eye(4)
        transform[:3, :3] = world_to_base @ d.cam_xmat[cam].reshape(3, 3) @ MUJOCO_TO_OPENCV
        transform[:3, 3] = world_to_base @ (d.cam_xpos[cam] - d.xpos[base])
        return transform

    def _checked_camera(self, camera: str) -> str:
        if self.camera_size is None:
            raise RuntimeError("this task was created with camera_size=None; rendering is off.")
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}.")
        return camera

    def touches_cube(self) -> bool:
        m, d = self.sim.model, self.sim.data
        cube_body = self.cube_body_id
        for i in range(d.ncon):
            c = d.contact[i]
            bodies = {m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]}
            if cube_body in bodies and bodies & self._gripper_bodies:
                return True
        return False

    def stage_conditions(self, options: MeasureOptions = DEFAULT_MEASURES) -> tuple[bool, bool, bool, bool, bool]:
        """Whether each stage of `progress.STAGES` holds now, each judged alone (`StageTracker` orders them).

        approach: the cube in the base's reach region (`measures.in_reach`); grasp: the gripper
        touches the cube and it is `LIFTED` off the table; transport: held, and at most half its
        starting x-y distance from the target; placement: resting on the target; success: placed
        and released. `is_success` is the last condition alone; episodes are judged on the
        ordered stages (`measures.EpisodeMonitor`).
        """
        if self.layout is None:
            return (False,) * len(STAGES)
        cube = self.cube_pose()[:3]
        touching = self.touches_cube()
        held = touching and cube[2] > TABLE_TOP + CUBE_HALF + LIFTED
        to_target = float(np.linalg.norm(cube[:2] - self.layout.target))
        placed = to_target < TARGET_RADIUS and cube[2] < TABLE_TOP + CUBE_HALF + 0.01
        return (
            in_reach(self.base_pose_xy_yaw(), cube[:2], options),
            bool(held),
            bool(held and to_target <= 0.5 * self._start_distance),
            bool(placed),
            bool(placed and not touching),
        )

    def is_success(self) -> bool:
        return self.stage_conditions()[-1]

    def update_monitor(self, monitor: EpisodeMonitor) -> int:
        """Feed `monitor` this control step's state (stages under its options, base, cube); stages reached."""
        base, cube = self.base_pose_xy_yaw(), self.cube_pose()[:3]
        reached = monitor.update(self.stage_conditions(monitor.options), base, self.base_velocity(), cube[:2])
        monitor.update_gripper(self.gripper_opening(), self.tcp_position(), cube, base)
        return reached

    # ── perturbations ───────────────────────────────────────────────────────

    def displace_base(self, delta: np.ndarray) -> None:
        """Add world (dx, dy, dyaw) to the base pose, keeping its velocity (a push, not a reset)."""
        self.sim.data.qpos[self.base_qpos_addr] += delta
        self.sim.forward()

    def place_cube(self, x: float, y: float, yaw: float) -> None:
        """Put the cube at rest on the table at world (x, y) and `yaw`, wherever it was."""
        start, _ = self._cube_qpos
        self.sim.data.qpos[start : start + 7] = np.concatenate([[x, y, TABLE_TOP + CUBE_HALF], _yaw_quat_wxyz(yaw)])
        dof = self.sim.model.get_joint_qvel_addr(self.cube.joints[0])
        self.sim.data.qvel[dof[0] : dof[1]] = 0.0
        self.sim.forward()
