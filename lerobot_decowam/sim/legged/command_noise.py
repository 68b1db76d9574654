"""Noise on the commands an expert executes while its clean commands are recorded (DART, Laskey et al. 2017).

A demonstrator that never errs only visits the states on its own path, so a policy trained on it
has never seen how to come back from the small errors it makes in closed loop. Executing each
command plus seeded, temporally correlated noise moves the robot off that path; the expert,
which replans from the true state (the base controller and the re-grasp), keeps labelling what
it would do from there. The dataset's actions are the clean commands, the states and images
those of the perturbed episode.

The noise of each channel group is an Ornstein-Uhlenbeck process with stationary standard
deviation `arm` (rad) or `base` (m/s, rad/s) and correlation time `correlation_s`: white noise
of the same size would mostly be filtered out by the arm's position servos.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import interface


@dataclass(frozen=True)
class CommandNoise:
    """Stationary standard deviations of the noise per channel group and its correlation time."""

    arm: float = 0.0  # rad, on each of the 6 joint targets
    base: float = 0.0  # m/s on vx and vy, rad/s on wz
    correlation_s: float = 0.5

    def __post_init__(self) -> None:
        if self.arm < 0 or self.base < 0:
            raise ValueError(f"command noise must be non-negative, got arm={self.arm} and base={self.base}.")
        if self.correlation_s <= 0:
            raise ValueError(f"the noise correlation time must be positive, got {self.correlation_s} s.")

    @property
    def active(self) -> bool:
        return self.arm > 0 or self.base > 0

    def process(self, seed: int, control_hz: int = interface.CONTROL_HZ) -> NoiseProcess:
        """A fresh noise sequence for the episode of `seed`: the same seed always draws the same noise."""
        return NoiseProcess(self, np.random.default_rng([seed, 0xDA27]), control_hz)


class NoiseProcess:
    """Call once per control step: (14,) command -> the command to execute, the clean one plus the noise."""

    def __init__(self, noise: CommandNoise, rng: np.random.Generator, control_hz: int):
        self.decay = float(np.exp(-1.0 / (noise.correlation_s * control_hz)))
        self.scale = np.zeros(interface.DIM)
        self.scale[interface.ARM] = noise.arm
        self.scale[interface.BASE] = noise.base
        self.rng = rng
        self.state = self.scale * rng.standard_normal(interface.DIM)  # start in the stationary distribution

    def __call__(self, command: np.ndarray) -> np.ndarray:
        executed = command + self.state
        innovation = np.sqrt(1.0 - self.decay**2) * self.scale * self.rng.standard_normal(interface.DIM)
        self.state = self.decay * self.state + innovation
        return executed
