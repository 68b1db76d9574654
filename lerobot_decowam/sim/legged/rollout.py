"""Run one episode of `LeggedPickPlace` under a stream of 14-D commands and log every sensor on the sim clock.

At control step k (time t_k = k / CONTROL_HZ) the arm, gripper and base are sampled, the
cameras every `camera_every` steps, then command k is logged at t_k and applied until t_k+1;
after the last command one more sensor sample closes the episode. Commands are rounded to
float32 before they are applied, so the logged commands replay the episode bit for bit, unless
`noise` perturbs what is executed (the log then holds the clean commands; see `command_noise`)
or a `perturbation` moved the base or the cube.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from . import interface
from .command_noise import NoiseProcess
from .perturbation import Perturbation
from .progress import StageTracker
from .raw_recorder import EpisodeLog
from .task import CAMERAS, LeggedPickPlace


def camera_intrinsics(fovy_deg: float, height: int, width: int) -> np.ndarray:
    """(3, 3) pinhole matrix of a MuJoCo camera (square pixels, principal point at the centre)."""
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def _sense(task: LeggedPickPlace, log: EpisodeLog, with_cameras: bool, depth: bool) -> None:
    t = task.time
    log.add("arm", t, qpos=task.arm_qpos(), qvel=task.arm_qvel(), effort=task.arm_effort())
    log.add("gripper", t, position=task.gripper_opening())
    log.add("base", t, velocity=task.base_velocity(), pose=task.base_pose())
    if with_cameras:
        for camera in CAMERAS:
            if depth:
                rgb, millimetres = task.camera_rgbd(camera)
                log.add(f"camera/{camera}", t, rgb=rgb, depth=millimetres)
            else:
                log.add(f"camera/{camera}", t, rgb=task.camera_image(camera))


def record_rollout(
    task: LeggedPickPlace,
    seed: int,
    commands: Iterable[np.ndarray],
    camera_every: int = 2,
    depth: bool = False,
    progress: StageTracker | None = None,
    noise: NoiseProcess | None = None,
    perturbation: Perturbation | None = None,
) -> tuple[EpisodeLog, bool]:
    """Reset to `seed`, apply `commands` (each (14,), read lazily) and return (log, success at the end).

    With `depth`, every camera sample also carries a uint16 depth image in millimetres.
    `progress`, when given, is reset and then updated at every control step, the reset included.
    `noise`, when given, maps each logged command to the one executed. `perturbation`, reset to
    `seed` here and triggered by `progress`'s stages, is applied before each control step as
    `lerobot-eval` applies it.

    `commands` may be a generator that reads the task (a privileged expert): it is advanced
    only after the task has been reset and each step's sensors have been sampled.
    """
    if camera_every < 1:
        raise ValueError(f"camera_every must be a positive number of control steps, got {camera_every}.")
    if perturbation is not None and progress is None:
        raise ValueError("a perturbation is triggered by stages: pass `progress` with it.")
    task.reset_episode(seed)
    if perturbation is not None:
        perturbation.reset(seed)
    if progress is not None:
        progress.reset()
        progress.update(task.stage_conditions())
        if perturbation is not None:
            perturbation.arm(progress.first_step)
    log = EpisodeLog()
    if task.camera_size is not None:
        height, width = task.camera_size
        model = task.sim.model
        for camera in CAMERAS:
            log.intrinsics[camera] = camera_intrinsics(model.cam_fovy[model.camera_name2id(camera)], height, width)
            extrinsics = task.camera_extrinsics(camera)
            if extrinsics is not None:
                log.extrinsics[camera] = extrinsics
    k = 0
    for command in commands:
        _sense(task, log, task.camera_size is not None and k % camera_every == 0, depth)
        command = np.asarray(command, dtype=np.float32)
        if command.shape != (interface.DIM,):
            raise ValueError(f"command {k} has shape {command.shape}; expected ({interface.DIM},).")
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
        if progress is not None:
            progress.update(task.stage_conditions())
            if perturbation is not None:
                perturbation.arm(progress.first_step)
        k += 1
    _sense(task, log, task.camera_size is not None and k % camera_every == 0, depth)
    return log, task.is_success()
