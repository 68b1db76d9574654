"""Sensor streams sampled at a legged robot's own rates, with clock jitter, on the physics clock.

The default recording samples every stream at the 30 Hz control steps, so the converter's 15 Hz
grid lands on samples and its multi-rate alignment is never exercised. `NativeRates` samples as
ARMDOG's robot logs (`ARMDOG_RAW_SCHEMA.md`): arm 200 Hz, gripper 100 Hz, base 50 Hz, cameras
30 Hz, each stream from its own seeded phase with every sample time drawn around its nominal one
(sd `jitter_s`, rounded to the 600 Hz physics steps, the only instants the simulator has), and
base commands issued at `base_command_hz` and held in between, as a legged base controller takes
them. Timestamps are the true sample times, so the simulator's state at any grid time is known
and the converter's output can be checked against it (`TrueState`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import SimOptionError
from .interface import CONTROL_HZ, PHYSICS_HZ

SENSOR_STREAMS = ("arm", "gripper", "base", "camera")


@dataclass(frozen=True)
class NativeRates:
    """Nominal rate (Hz) of every sensor stream, the base command rate, and the sampling jitter (s)."""

    arm_hz: float = 200.0
    gripper_hz: float = 100.0
    base_hz: float = 50.0
    camera_hz: float = 30.0
    base_command_hz: float = 5.0
    jitter_s: float = 0.001

    def __post_init__(self) -> None:
        for name in SENSOR_STREAMS:
            hz = getattr(self, f"{name}_hz")
            if not 0 < hz <= PHYSICS_HZ / 2:
                raise SimOptionError(
                    f"`{name}_hz` must lie in (0, {PHYSICS_HZ // 2}] (half the {PHYSICS_HZ} Hz physics rate), got {hz}."
                )
        held = CONTROL_HZ / self.base_command_hz if self.base_command_hz > 0 else 0.0
        if held < 1 or held != int(held):
            raise SimOptionError(
                f"`base_command_hz` must divide the {CONTROL_HZ} Hz control rate (30, 15, 10, 6, 5, 3, ...), "
                f"got {self.base_command_hz}: a base command is held for whole control steps."
            )
        fastest = max(getattr(self, f"{name}_hz") for name in SENSOR_STREAMS)
        if not 0 <= self.jitter_s < 0.5 / fastest:
            raise SimOptionError(
                f"`jitter_s` must lie in [0, {0.5 / fastest:.4f}) s, half the fastest stream's period, "
                f"got {self.jitter_s}: larger jitter reorders samples."
            )

    @property
    def base_command_every(self) -> int:
        """Control steps each base command is held for."""
        return round(CONTROL_HZ / self.base_command_hz)


class StreamClock:
    """The physics steps at which one stream is sampled: a seeded phase, then jittered nominal times.

    Sample i is due at physics step round(phase + i * period + jitter_i), never before the step
    after sample i-1; the jitter does not accumulate, so the measured rate is the nominal one.
    """

    def __init__(self, hz: float, jitter_s: float, rng: np.random.Generator):
        self.period = PHYSICS_HZ / hz
        self.jitter = jitter_s * PHYSICS_HZ
        self.rng = rng
        self.ideal = float(rng.uniform(0.0, self.period))
        self.last = -1
        self.next = self._draw()

    def _draw(self) -> int:
        return max(self.last + 1, round(self.ideal + self.rng.normal(0.0, self.jitter)))

    def due(self, step: int) -> bool:
        """Whether the stream samples at physics step `step` (called once per step, in order)."""
        if step < self.next:
            return False
        self.last = step
        self.ideal += self.period
        self.next = self._draw()
        return True


def stream_clocks(rates: NativeRates, seed: int) -> dict[str, StreamClock]:
    """One clock per sensor stream, seeded by the episode's seed: the same schedule at every run."""
    rng = np.random.default_rng([seed, 0x5A7E])
    return {name: StreamClock(getattr(rates, f"{name}_hz"), rates.jitter_s, rng) for name in SENSOR_STREAMS}


@dataclass
class TrueState:
    """The simulator's 14-D state (`task.state()`) at every physics step of an episode, and the
    14-D command in force from each control step on (what was executed, base held)."""

    t: list[float] = field(default_factory=list)
    state: list[np.ndarray] = field(default_factory=list)
    command_t: list[float] = field(default_factory=list)
    command: list[np.ndarray] = field(default_factory=list)

    def add(self, t: float, state: np.ndarray) -> None:
        self.t.append(t)
        self.state.append(np.asarray(state, dtype=np.float64))

    def add_command(self, t: float, command: np.ndarray) -> None:
        self.command_t.append(t)
        self.command.append(np.asarray(command, dtype=np.float64))

    def state_at(self, times: np.ndarray) -> np.ndarray:
        """(K, 14) state at `times`, linear between physics steps (1/600 s apart)."""
        from lerobot_decowam.armdog.align import interp_linear

        return interp_linear(np.asarray(self.t), np.stack(self.state), np.asarray(times))

    def command_at(self, times: np.ndarray) -> np.ndarray:
        """(K, 14) command in force at `times`: the last one issued at or before each (-1 ns of rounding).

        Written apart from the converter's `align.hold_indices` on purpose: the commands are logged at
        these same times, so sharing it would check the converter's hold against itself.
        """
        issued = np.searchsorted(np.asarray(self.command_t), np.asarray(times) + 1e-9, side="right") - 1
        if (issued < 0).any():
            raise ValueError("a time precedes the first command.")
        return np.stack(self.command)[issued]
