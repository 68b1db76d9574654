"""The expert that starts its descent while the base docks (`Expert(reach_within=...)`, `record --reach-within`).

robosuite runs only in a subprocess (see `test_legged.py`).
"""

from __future__ import annotations

import json
import subprocess
import sys

from .test_expert_pauses import EXPERT_COMMANDS
from .test_legged import ENV, python

SEED = 101
DESCENT_STEPS = round(0.8 * 30)  # `expert.DESCENT` at the 30 Hz control rate

EPISODES = (
    EXPERT_COMMANDS
    + f"""
task = LeggedPickPlace("short", camera_size=None)
out = {{}}
for reach_within in (None, 0.03):
    expert = Expert(task, pauses=False, reach_within=reach_within)
    success, a = commanded(expert, {SEED})
    closed = int(np.argmax(a[:, interface.GRIPPER] < 0.01))  # the first step the gripper is commanded shut
    arm, base = a[:, interface.ARM], a[:, interface.BASE]
    # The descent: the steps in the 2 s before the closure at which the arm's command moves.
    window = range(closed - 60, closed)
    descent = [k for k in window if np.abs(arm[k] - arm[k - 1]).max() > 1e-4]
    driving = [k for k in descent if np.abs(base[k, :2]).max() > 0.005]
    out[str(reach_within)] = dict(success=success, attempts=expert.attempts, closed=closed,
                                  descent=len(descent), driving=len(driving))
task.close()
print(json.dumps(out))
"""
)


def test_the_expert_descends_while_the_base_docks_and_still_succeeds(tmp_path):
    runs = json.loads(python("-c", EPISODES, cwd=tmp_path))
    docked_first, coordinated = runs["None"], runs["0.03"]
    assert docked_first["success"] and coordinated["success"]
    assert docked_first["attempts"] == coordinated["attempts"] == 1
    # Docked first, the base has braked before the arm moves; coordinated, it drives through the descent.
    assert docked_first["driving"] <= 2, docked_first
    assert coordinated["driving"] >= DESCENT_STEPS - 2, coordinated
    # The hover while the base creeps its last 3 cm is gone, so the gripper closes earlier.
    assert coordinated["closed"] < docked_first["closed"] - 10, (coordinated, docked_first)


def test_the_record_flag_refuses_a_distance_that_is_not_positive(tmp_path):
    command = [sys.executable, "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(tmp_path),
               "--episodes", "1", "--seed", str(SEED), "--reach-within", "0"]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=600)
    assert result.returncode == 2
    assert "--reach-within is the base's distance to its dock in metres, > 0; got 0.0." in result.stderr
    assert not list(tmp_path.rglob("*.hdf5"))
