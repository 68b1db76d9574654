"""The expert without its pauses (`Expert(pauses=False)`, `record --no-pauses`).

robosuite runs only in a subprocess (see `test_legged.py`).
"""

from __future__ import annotations

import json

from .test_legged import python

SEED = 101
# The script's still segments at the 30 Hz control rate: the hover after docking (0.8 s), before and
# after closing (0.2 s, 0.4 s), after placing and after opening (0.2 s, 0.3 s) and at the end (0.3 s).
PAUSE_STEPS = round((0.8 + 0.2 + 0.4 + 0.2 + 0.3 + 0.3) * 30)

# The prelude of a subprocess script: `commanded(expert, seed)` runs one episode and returns whether it
# succeeded and every command the expert gave, `[steps, 14]`.
EXPERT_COMMANDS = """
import json
import numpy as np
from lerobot_decowam.sim.legged import interface
from lerobot_decowam.sim.legged.expert import Expert
from lerobot_decowam.sim.legged.rollout import record_rollout
from lerobot_decowam.sim.legged.task import LeggedPickPlace

def commanded(expert, seed):
    commands = []
    def kept(stream):
        for command in stream:
            commands.append(command.copy())
            yield command
    _, success = record_rollout(expert.task, seed, kept(expert.commands()))
    return success, np.array(commands)
"""

EPISODES = (
    EXPERT_COMMANDS
    + f"""
task = LeggedPickPlace("short", camera_size=None)
out = {{}}
for pauses in (True, False):
    expert = Expert(task, pauses)
    success, a = commanded(expert, {SEED})
    closed = int(np.argmax(a[:, interface.GRIPPER] < 0.01))  # the first step the gripper is commanded shut
    arm = a[:, interface.ARM]
    # Steps from that one to the first arm motion after it: the lift.
    moving = np.abs(np.diff(arm[closed:], axis=0)).max(axis=1) > 1e-9
    out[str(pauses)] = dict(success=success, attempts=expert.attempts, steps=len(a),
                            closed_to_lift=int(np.argmax(moving)))
task.close()
print(json.dumps(out))
"""
)


def test_without_pauses_the_expert_still_succeeds_and_only_its_pauses_are_gone(tmp_path):
    runs = json.loads(python("-c", EPISODES, cwd=tmp_path))
    paused, brisk = runs["True"], runs["False"]
    assert paused["success"] and brisk["success"]
    assert paused["attempts"] == brisk["attempts"] == 1
    # The same motions, each at its own pace: the episode is shorter by the pauses alone.
    assert abs(paused["steps"] - brisk["steps"] - PAUSE_STEPS) <= 2, (paused["steps"], brisk["steps"])
    # With pauses the arm waits 0.4 s after closing; without, it lifts at the next step.
    assert paused["closed_to_lift"] == round(0.4 * 30)
    assert brisk["closed_to_lift"] == 0


def test_the_record_flag_records_the_expert_without_pauses(tmp_path):
    summaries = {}
    for flags in ([], ["--no-pauses"]):
        out = python(
            "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(tmp_path / f"raw{len(flags)}"),
            "--episodes", "1", "--seed", str(SEED), "--variant", "short", "--camera-size", "16x16", *flags,
            cwd=tmp_path,
        )  # fmt: skip
        summaries[bool(flags)] = json.loads(out)["episodes"][0]
    assert summaries[False]["success"] and summaries[True]["success"]
    assert abs(summaries[False]["steps"] - summaries[True]["steps"] - PAUSE_STEPS) <= 2
