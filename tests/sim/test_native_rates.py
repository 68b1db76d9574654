"""Recording at the robot's native stream rates, and the converter's alignment against the true state.

robosuite runs only in a subprocess (see `test_legged.py`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_decowam.sim.legged.errors import SimOptionError
from lerobot_decowam.sim.legged.interface import PHYSICS_HZ
from lerobot_decowam.sim.legged.native_rates import NativeRates, StreamClock
from lerobot_decowam.sim.legged.record import main as record_main

from .test_legged import python


def sample_steps(hz: float, jitter_s: float, seed: int, steps: int = 6000) -> np.ndarray:
    clock = StreamClock(hz, jitter_s, np.random.default_rng(seed))
    return np.array([step for step in range(steps) if clock.due(step)])


def test_stream_clock_keeps_its_nominal_rate_under_jitter():
    regular = sample_steps(200.0, 0.0, seed=1)
    assert set(np.diff(regular)) == {3}  # 600 Hz physics / 200 Hz
    jittered = sample_steps(200.0, 0.001, seed=1)
    intervals = np.diff(jittered)
    assert intervals.min() >= 1 and len(set(intervals)) > 2  # irregular, never two samples at one step
    assert abs(len(jittered) - 2000) <= 1  # 10 s at 200 Hz: the jitter does not accumulate
    assert np.array_equal(jittered, sample_steps(200.0, 0.001, seed=1))
    assert not np.array_equal(jittered, sample_steps(200.0, 0.001, seed=2))
    # Each stream starts at its own phase, so streams of one rate do not sample together.
    phases = {int(sample_steps(50.0, 0.0, seed=seed)[0]) for seed in range(8)}
    assert len(phases) > 1 and max(phases) < PHYSICS_HZ / 50


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (dict(base_command_hz=4.0), "`base_command_hz` must divide the 30 Hz control rate"),
        (dict(arm_hz=1000.0), "`arm_hz` must lie in (0, 300]"),
        (dict(jitter_s=0.01), "`jitter_s` must lie in [0, 0.0025) s"),
    ],
)
def test_inconsistent_rates_are_one_sentence(options, message):
    with pytest.raises(SimOptionError, match=message.replace("(", r"\(").replace("[", r"\[").replace(")", r"\)")):
        NativeRates(**options)


def test_a_malformed_native_rate_flag_is_one_sentence(tmp_path, capsys):
    with pytest.raises(SystemExit) as stopped:
        record_main(["--raw-root", str(tmp_path / "raw"), "--episodes", "1", "--native-rates", "legs_hz=200"])
    assert stopped.value.code == 2
    assert "--native-rates takes ['arm_hz', 'base_command_hz', 'base_hz', 'camera_hz', 'gripper_hz', 'jitter_s']" in (
        capsys.readouterr().err
    )


NATIVE = """
import itertools, json, sys
import numpy as np
from lerobot_decowam.sim.legged.conversion_check import alignment_errors
from lerobot_decowam.sim.legged.expert import Expert
from lerobot_decowam.sim.legged.native_rates import NativeRates, TrueState
from lerobot_decowam.sim.legged.raw_recorder import write_raw_episode
from lerobot_decowam.sim.legged.rollout import record_rollout
from lerobot_decowam.sim.legged.task import LeggedPickPlace

task = LeggedPickPlace("near", camera_size=(32, 32))
truth = TrueState()
log, _ = record_rollout(task, 100, itertools.islice(Expert(task).commands(), 120), rates=NativeRates(), truth=truth)
task.close()
path = write_raw_episode(sys.argv[1], log, instruction="pick", episode_id="native", success=False, robot_type="sim")
out = {"errors": alignment_errors(path, truth), "t": {s: log.array(s, "t").tolist() for s in log.samples},
       "base_command": log.array("command", "base_velocity").tolist()}
print(json.dumps(out))
"""


def test_native_rate_streams_convert_to_the_true_state_at_the_grid_times(tmp_path):
    out = json.loads(python("-c", NATIVE, str(tmp_path / "native.hdf5"), cwd=tmp_path))
    times, errors = {name: np.array(t) for name, t in out["t"].items()}, out["errors"]
    # 120 control steps are 4 s: each stream at its own rate, none of them on the control clock.
    for stream, hz in {"arm": 200, "gripper": 100, "base": 50, "camera/head": 30, "command": 30}.items():
        assert abs(len(times[stream]) - 4 * hz) <= 2, stream
        assert errors[f"rate_{stream.replace('/', '_')}_hz"] == pytest.approx(hz, rel=0.02)
    on_control_clock = np.isclose((times["arm"] * 30) % 1, 0, atol=1e-6) | np.isclose((times["arm"] * 30) % 1, 1)
    assert on_control_clock.mean() < 0.5
    # Base commands are updated every 6 control steps (5 Hz) and held in between.
    base = np.array(out["base_command"])
    changes = np.flatnonzero(np.abs(np.diff(base, axis=0)).max(axis=1) > 0) + 1
    assert len(changes) > 3 and (changes % 6 == 0).all()
    # The converter's grid lies between samples: interpolated state within a few 1e-5 rad of the truth
    # (holding the last arm sample instead would be off by ~1e-3 rad at these joint speeds), and the
    # action exactly the command in force at each grid time.
    assert errors["frames"] >= 55
    assert 0 < errors["state_arm_max"] < 5e-4
    assert errors["state_gripper_max"] < 5e-3
    assert errors["state_base_max"] < 0.05
    assert errors["action_max"] == 0.0
