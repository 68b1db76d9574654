"""Demonstrations that grasp from an imperfect dock: seeded docking offsets the expert makes up for with the arm.

robosuite runs only in a subprocess (see `test_legged.py`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_decowam.sim.legged.dock_error import DockError
from lerobot_decowam.sim.legged.errors import SimOptionError
from lerobot_decowam.sim.legged.record import main as record_main

from .test_legged import python


def test_offsets_are_seeded_bounded_and_drawn_for_the_chosen_share():
    error = DockError(ahead=0.02, side=0.03, yaw=0.04, fraction=0.5)
    offsets = {seed: error.offset(seed) for seed in range(400)}
    assert all(np.array_equal(offsets[s], error.offset(s)) for s in range(5) if offsets[s] is not None)
    drawn = np.array([o for o in offsets.values() if o is not None])
    assert 0.4 < len(drawn) / len(offsets) < 0.6
    assert (np.abs(drawn) <= [0.02, 0.03, 0.04]).all()
    # Uniform within the bounds: both signs, and reaching near them.
    assert (np.abs(drawn).max(axis=0) > [0.019, 0.029, 0.039]).all() and (drawn.min(axis=0) < 0).all()
    assert DockError(fraction=0.0).offset(3) is None
    assert DockError(fraction=1.0).offset(3) is not None


def test_bad_bounds_are_one_sentence(tmp_path, capsys):
    with pytest.raises(SimOptionError, match="docking error bounds must be non-negative"):
        DockError(side=-0.01)
    with pytest.raises(SystemExit) as stopped:
        record_main(["--raw-root", str(tmp_path / "raw"), "--episodes", "1", "--dock-error", "fraction=2"])
    assert stopped.value.code == 2
    assert "--dock-error: the docking error fraction must lie in [0, 1], got 2.0." in capsys.readouterr().err
    assert not (tmp_path / "raw").exists()


DOCKING = """
import json
import numpy as np
from lerobot_decowam.sim.legged import interface
from lerobot_decowam.sim.legged.expert import Expert
from lerobot_decowam.sim.legged.rollout import record_rollout
from lerobot_decowam.sim.legged.task import LeggedPickPlace

task = LeggedPickPlace("near", camera_size=None)
expert, out = Expert(task), {}

def watched(commands, seen):
    # The base pose when the gripper starts to close, against the docking pose of the cube's start.
    start = None
    for command in commands:
        if start is None:
            start = task.cube_pose()[:2].copy()
        if command[interface.GRIPPER] < 0.5 and "docked" not in seen:
            seen["docked"] = (task.base_pose_xy_yaw() - [start[0] - task.layout.dock, start[1], 0.0]).tolist()
        yield command

for name, offset in {"clean": None, "offset": [0.015, -0.025, 0.03]}.items():
    seen = {}
    _, success = record_rollout(task, 101, watched(expert.commands(offset), seen))
    out[name] = {"success": success, "attempts": expert.attempts, **seen}
task.close()
print(json.dumps(out))
"""


def test_the_expert_docks_at_the_offset_and_still_grasps(tmp_path):
    runs = json.loads(python("-c", DOCKING, cwd=tmp_path))
    for run in runs.values():
        assert run["success"] and run["attempts"] == 1
    # The expert docks within its 5 mm / 0.005 rad tolerance of where it was sent.
    np.testing.assert_allclose(runs["clean"]["docked"], [0.0, 0.0, 0.0], atol=0.006)
    np.testing.assert_allclose(runs["offset"]["docked"], [0.015, -0.025, 0.03], atol=0.006)
