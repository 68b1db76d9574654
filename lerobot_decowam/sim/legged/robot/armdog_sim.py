"""`ArmdogSim`: the `armdog_sim` environment behind LeRobot's `Robot` interface, in real time.

What `lerobot-rollout` sees is what hardware gives it: named scalar features (the 14 state
channels, `.pos` for joints, gripper and padding, `.vel` for the base's measured velocity;
with `object_in_state` channels 10-12 are the cube's position, `object_x.pos` to `object_z.pos`),
one `(H, W, 3)` image per camera, and a 14-channel command named as the state without the cube. With
`real_time`, every call first advances the simulation to the wall clock (times `time_scale`)
at the 30 Hz control rate, holding the last command meanwhile: a policy that stalls leaves
the robot executing its last command, exactly as on the robot. A partial command (LeRobot's
return to the initial position sends only the `.pos` channels) changes only the channels it
names.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.robots import Robot

from .. import interface
from ..env_config import POLICY_HZ, TASKS
from ..interface import CAMERAS, CONTROL_HZ
from .config_armdog_sim import ArmdogSimConfig


def scalar_features(object_in_state: bool = False) -> list[str]:
    """The 14 state channels as robot features; the commands are `scalar_features()` (padding, no cube)."""
    # LeRobot's rollout routes only `.pos` and `.vel` scalars to the policy: the base velocity is `.vel`.
    base = interface.NAMES[interface.BASE]
    return [f"{name}.{'vel' if name in base else 'pos'}" for name in interface.state_names(object_in_state)]


FEATURES = scalar_features()


class ArmdogSim(Robot):
    """The simulated legged manipulator (one episode from `config.seed`) as a LeRobot robot."""

    config_class = ArmdogSimConfig
    name = "armdog_sim"

    def __init__(self, config: ArmdogSimConfig):
        super().__init__(config)
        self.config = config
        self._env = None
        self._command = np.zeros(interface.DIM)
        self._commands: list[list[float]] = []  # [time (s), 14 channels] per command sent
        self._start = 0.0
        self._control_steps = 0
        self._state_features = scalar_features(config.object_in_state)

    @property
    def observation_features(self) -> dict[str, Any]:
        size = (self.config.observation_height, self.config.observation_width, 3)
        return {**dict.fromkeys(self._state_features, float), **dict.fromkeys(CAMERAS, size)}

    @property
    def action_features(self) -> dict[str, type]:
        return dict.fromkeys(FEATURES, float)

    @property
    def is_connected(self) -> bool:
        return self._env is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # a simulation needs no calibration

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        """Build the simulation and reset it to `config.seed`'s layout; the episode's clock starts now."""
        del calibrate
        if self._env is not None:
            raise RuntimeError(f"{self} is already connected.")
        from ..gym_env import LeggedPickPlaceEnv  # robosuite: imported only when a robot is used

        config = self.config
        self._env = LeggedPickPlaceEnv(
            TASKS[config.task],
            config.observation_height,
            config.observation_width,
            measures=asdict(config.measures),
            perturbation=asdict(config.perturbation),
            object_in_state=config.object_in_state,
        )
        self._env.reset(seed=config.seed)
        # The robot stands still until the first command: hold the measured arm pose, gripper open.
        self._command = np.asarray(self._env.sim_task.state(), dtype=np.float64)
        self._command[interface.BASE] = 0.0
        self._commands, self._control_steps = [], 0
        self._start = time.perf_counter()

    def _simulated_seconds(self) -> float:
        return self._control_steps / CONTROL_HZ

    def _advance(self, control_steps: int) -> None:
        if control_steps > 0:
            self._env.advance(self._command, control_steps)
            self._control_steps += control_steps

    def _catch_up(self) -> None:
        """In real time, advance the simulation to the wall clock with the held command."""
        if self.config.real_time:
            due = int((time.perf_counter() - self._start) * self.config.time_scale * CONTROL_HZ)
            self._advance(due - self._control_steps)

    def _connected(self) -> None:
        if self._env is None:
            raise RuntimeError(f"{self} is not connected; call `connect()` first.")

    def get_observation(self) -> dict[str, Any]:
        self._connected()
        self._catch_up()
        observation = self._env.observe()
        state = observation["agent_pos"]
        return {
            **{name: float(value) for name, value in zip(self._state_features, state, strict=True)},
            **{camera: observation["pixels"][camera] for camera in CAMERAS},
        }

    def send_action(self, action: dict[str, Any]) -> dict[str, Any]:
        """Command the channels named in `action` (the others keep their last value); returns what was sent."""
        unknown = sorted(set(action) - set(FEATURES))
        if unknown:
            raise ValueError(f"armdog_sim has no action channels {unknown}; its channels are {FEATURES}.")
        self._connected()
        self._catch_up()
        for index, name in enumerate(FEATURES):
            if name in action:
                self._command[index] = float(action[name])
        self._commands.append([self._simulated_seconds(), *self._command.tolist()])
        if not self.config.real_time:
            self._advance(CONTROL_HZ // POLICY_HZ)
        return {name: float(self._command[i]) for i, name in enumerate(FEATURES) if name in action}

    def episode_record(self) -> dict[str, Any]:
        """The env's episode record, the simulated and commanded duration, and every command sent."""
        self._connected()
        return {
            **self._env.episode_record(),
            "real_time": self.config.real_time,
            "time_scale": self.config.time_scale,
            "simulated_s": self._simulated_seconds(),
            "command_channels": FEATURES,
            "commands": self._commands,
        }

    def disconnect(self) -> None:
        """Write the episode record (with `episode_records`) and close the simulation."""
        if self._env is None:
            return
        self._catch_up()
        if self.config.episode_records:
            from ..gym_env import write_episode_record

            write_episode_record(Path(self.config.episode_records), self.config.seed, self.episode_record())
        self._env.close()
        self._env = None
