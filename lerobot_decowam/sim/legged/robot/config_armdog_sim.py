"""The simulated legged manipulator's robot config; light, as plugin discovery imports it."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from ..env_config import TASKS
from ..errors import SimOptionError
from ..measures import MeasureOptions  # numpy only
from ..perturbation import PerturbationOptions  # numpy only


@RobotConfig.register_subclass("armdog_sim")
@dataclass
class ArmdogSimConfig(RobotConfig):
    """`lerobot-rollout --robot.type=armdog_sim --fps=15`: one episode of an `armdog_sim` task.

    `task` is a key of the env's `TASKS` and `seed` its initial layout (the same as
    `lerobot-eval` and recording with that seed). With `real_time` the simulation follows the
    wall clock, holding the last command while the policy computes, as a robot does; without,
    each `send_action` advances one 15 Hz period, whatever the time taken. `time_scale` is the
    simulated seconds per wall-clock second: below 1 it slows the world down for a computer that
    cannot simulate, render and infer in real time (then run `lerobot-rollout --fps` at
    15 x `time_scale`, so every latency keeps its size in simulated time). `measures` and
    `perturbation` are the env's options; `episode_records`, a folder, receives the episode's
    record at disconnect (`seed_<seed>.json`: stages, completion time, and every command sent).
    `object_in_state` puts the cube's position in the base frame into state channels 10-12, as
    the env's option of that name, for a policy trained on data converted with `--object-in-state`.
    """

    task: str = "PickPlaceShort-v0"
    seed: int = 1000
    observation_height: int = 96
    observation_width: int = 128
    real_time: bool = True
    time_scale: float = 1.0
    measures: MeasureOptions = field(default_factory=MeasureOptions)
    perturbation: PerturbationOptions = field(default_factory=PerturbationOptions)
    episode_records: str | None = None
    object_in_state: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.task not in TASKS:
            raise SimOptionError(f"--robot.task must be one of {sorted(TASKS)}, got {self.task!r}.")
        if not self.time_scale > 0:
            raise SimOptionError(f"--robot.time_scale must be positive, got {self.time_scale}.")
