"""Run one episode of `LeggedPickPlace` under a stream of 14-D commands and log every sensor on the sim clock.

At control step k (time t_k = k / CONTROL_HZ) the arm, gripper and base are sampled, the
cameras every `camera_every` steps, then command k is logged at t_k and applied until t_k+1;
after the last command one more sensor sample closes the episode. Commands are rounded to
float32 before they are applied, so the logged commands replay the episode bit for bit, unless
`noise` perturbs what is executed (the log then holds the clean commands; see `command_noise`)
or a `perturbation` moved the base or the cube.

With `rates` (`native_rates`), the sensors are sampled instead at their own rates between
control steps, on the physics clock, and base commands are held for `rates.base_command_every`
control steps; `truth` then receives the simulator's state at every physics step.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from . import interface
from .command_noise import NoiseProcess
from .measures import EpisodeMonitor
from .native_rates import SENSOR_STREAMS, NativeRates, TrueState, stream_clocks
from .perturbation import Perturbation
from .raw_recorder import EpisodeLog
from .task import CAMERAS, LeggedPickPlace


def camera_intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """(3, 3) pinhole matrix of a MuJoCo camera (square pixels, principal point at the centre)."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def _sample(task: LeggedPickPlace, log: EpisodeLog, stream: str, t: float, depth: bool) -> None:
    """Log one sample of sensor `stream` (`native_rates.SENSOR_STREAMS`; `camera` is every camera) at `t`."""
    if stream == "arm":
        log.add("arm", t, qpos=task.arm_qpos(), qvel=task.arm_qvel(), effort=task.arm_effort())
    elif stream == "gripper":
        log.add("gripper", t, position=task.gripper_opening())
    elif stream == "base":
        log.add("base", t, velocity=task.base_velocity(), pose=task.base_pose())
        # The simulator knows where the cube is: logged as a tracked object, on the odometry's clock.
        log.add("object", t, position=task.cube_in_base())
    elif task.camera_size is not None:
        for camera in CAMERAS:
            if depth:
                rgb, millimetres = task.camera_rgbd(camera)
                log.add(f"camera/{camera}", t, rgb=rgb, depth=millimetres)
            else:
                log.add(f"camera/{camera}", t, rgb=task.camera_image(camera))


def _sense(task: LeggedPickPlace, log: EpisodeLog, with_cameras: bool, depth: bool) -> None:
    for stream in SENSOR_STREAMS if with_cameras else SENSOR_STREAMS[:-1]:
        _sample(task, log, stream, task.time, depth)


class _NativeSampler:
    """`task.physics_step_hook` that samples each sensor stream when its clock is due."""

    def __init__(self, task: LeggedPickPlace, log: EpisodeLog, rates: NativeRates, seed: int, depth: bool,
                 truth: TrueState | None):  # fmt: skip
        self.task, self.log, self.depth, self.truth = task, log, depth, truth
        self.clocks = stream_clocks(rates, seed)
        self.step = 0
        self._sample_due()

    def __call__(self) -> None:
        self.step += 1
        self._sample_due()

    def _sample_due(self) -> None:
        t = self.step / interface.PHYSICS_HZ
        for stream, clock in self.clocks.items():
            if clock.due(self.step):
                _sample(self.task, self.log, stream, t, self.depth)
        if self.truth is not None:
            self.truth.add(t, self.task.state())

    def close(self) -> None:
        """A last sample of every stream not sampled at the final step, so each covers the whole episode."""
        for stream, clock in self.clocks.items():
            if clock.last < self.step:
                _sample(self.task, self.log, stream, self.step / interface.PHYSICS_HZ, self.depth)


def record_rollout(
    task: LeggedPickPlace,
    seed: int,
    commands: Iterable[np.ndarray],
    camera_every: int = 2,
    depth: bool = False,
    monitor: EpisodeMonitor | None = None,
    noise: NoiseProcess | None = None,
    perturbation: Perturbation | None = None,
    rates: NativeRates | None = None,
    truth: TrueState | None = None,
) -> tuple[EpisodeLog, bool]:
    """Reset to `seed`, apply `commands` (each (14,), read lazily) and return (log, success at the end).

    With `depth`, every camera sample also carries a uint16 depth image in millimetres.
    `monitor`, when given, is reset and then fed at every control step, the reset included.
    `noise`, when given, maps each logged command to the one executed. `perturbation`, reset to
    `seed` here and triggered by what `monitor` sees, is applied before each control step as
    `lerobot-eval` applies it. With `rates`, `camera_every` is unused and `truth`, when given,
    receives the true state at every physics step and the command in force at every control step.

    `commands` may be a generator that reads the task (a privileged expert): it is advanced
    only after the task has been reset and each step's sensors have been sampled.
    """
    if camera_every < 1:
        raise ValueError(f"camera_every must be a positive number of control steps, got {camera_every}.")
    if perturbation is not None and monitor is None:
        raise ValueError("a perturbation is triggered by what the episode monitor sees: pass `monitor` with it.")
    task.reset_episode(seed)
    if perturbation is not None:
        perturbation.reset(seed)
    if monitor is not None:
        monitor.reset()
        task.update_monitor(monitor)
        if perturbation is not None:
            perturbation.arm(monitor)
    log = EpisodeLog()
    if task.camera_size is not None:
        height, width = task.camera_size
        model = task.sim.model
        for camera in CAMERAS:
            log.intrinsics[camera] = camera_intrinsics(model.cam_fovy[model.camera_name2id(camera)], height, width)
            extrinsics = task.camera_extrinsics(camera)
            if extrinsics is not None:
                log.extrinsics[camera] = extrinsics
    sampler = _NativeSampler(task, log, rates, seed, depth, truth) if rates is not None else None
    task.physics_step_hook = sampler
    k = 0
    base = np.zeros(3, dtype=np.float32)
    try:
        for command in commands:
            if sampler is None:
                _sense(task, log, task.camera_size is not None and k % camera_every == 0, depth)
            command = np.array(command, dtype=np.float32)
            if command.shape != (interface.DIM,):
                raise ValueError(f"command {k} has shape {command.shape}; expected ({interface.DIM},).")
            if rates is not None:
                if k % rates.base_command_every == 0:
                    base = command[interface.BASE].copy()
                command[interface.BASE] = base
                if truth is not None:
                    truth.add_command(task.time, command)
            log.add(
                "command",
                task.time,
                arm=command[interface.ARM],
                gripper=command[interface.GRIPPER],
                base_velocity=command[interface.BASE],
            )
            if perturbation is not None:
                perturbation.apply(task, k)
            executed = command.astype(np.float64)
            task.apply(executed if noise is None else noise(executed))
            if monitor is not None:
                task.update_monitor(monitor)
                if perturbation is not None:
                    perturbation.arm(monitor)
            k += 1
    finally:
        task.physics_step_hook = None
    if sampler is None:
        _sense(task, log, task.camera_size is not None and k % camera_every == 0, depth)
    else:
        if sampler.step != k * interface.PHYSICS_HZ // interface.CONTROL_HZ:
            raise RuntimeError(f"{sampler.step} physics steps in {k} control steps; the clocks disagree.")
        sampler.close()
    return log, task.is_success()
