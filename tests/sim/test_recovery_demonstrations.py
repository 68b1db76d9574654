"""Demonstrations off the expert's own path: noise on its executed commands, and a lost grasp it recovers from.

robosuite runs only in a subprocess (see `test_legged.py`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from lerobot_decowam.sim.legged import interface
from lerobot_decowam.sim.legged.command_noise import CommandNoise
from lerobot_decowam.sim.legged.perturbation import PerturbationOptions
from lerobot_decowam.sim.legged.record import chosen_perturbation
from lerobot_decowam.sim.legged.record import main as record_main

from .test_legged import python


def test_command_noise_is_seeded_correlated_and_only_on_the_arm_and_base():
    noise = CommandNoise(arm=0.02, base=0.05, correlation_s=0.5)
    clean = np.linspace(0.0, 1.0, interface.DIM)

    def draw(seed: int, steps: int) -> np.ndarray:
        process = noise.process(seed)
        return np.stack([process(clean) - clean for _ in range(steps)])

    draws = draw(3, 30_000)
    assert np.array_equal(draws[:50], draw(3, 50))
    assert not np.allclose(draws[:50], draw(4, 50))
    # Stationary sizes per group; nothing on the gripper or the padding.
    assert draws[:, interface.ARM].std() == pytest.approx(0.02, rel=0.15)
    assert draws[:, interface.BASE].std() == pytest.approx(0.05, rel=0.15)
    assert not draws[:, interface.GRIPPER].any() and not draws[:, 10:].any()
    # Correlated over 0.5 s at 30 Hz: consecutive draws nearly equal, draws 2 s apart nearly independent.
    arm = draws[:, 0]
    lag = {k: np.corrcoef(arm[:-k], arm[k:])[0, 1] for k in (1, 60)}
    assert lag[1] == pytest.approx(np.exp(-1 / 15), abs=0.02)
    assert abs(lag[60]) < 0.15


@pytest.mark.parametrize(
    ("flag", "value", "message"),
    [
        ("--command-noise", "arm=much", "--command-noise arm must be a number, got 'much'."),
        ("--command-noise", "legs=0.1", "--command-noise takes ['arm', 'base', 'correlation_s'], got 'legs'"),
        ("--command-noise", "arm=-1", "--command-noise: command noise must be non-negative"),
        ("--perturbation", "kind=wind", "--perturbation: perturbation kind must be one of"),
    ],
)
def test_a_malformed_recording_option_is_one_sentence(tmp_path, capsys, flag, value, message):
    with pytest.raises(SystemExit) as stopped:
        record_main(["--raw-root", str(tmp_path / "raw"), "--episodes", "1", flag, value])
    assert stopped.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "raw").exists()


RECOVERY = """
import json, sys
import numpy as np
from lerobot_decowam.sim.legged.command_noise import CommandNoise
from lerobot_decowam.sim.legged.expert import Expert
from lerobot_decowam.sim.legged.measures import EpisodeMonitor, MeasureOptions
from lerobot_decowam.sim.legged.perturbation import Perturbation, PerturbationOptions
from lerobot_decowam.sim.legged.rollout import record_rollout
from lerobot_decowam.sim.legged.task import CONTROL_HZ, LeggedPickPlace

task = LeggedPickPlace("near", camera_size=None)
expert, out = Expert(task), {}
runs = {
    "clean": {},
    "noisy": {"noise": CommandNoise(arm=0.01).process(100)},
    "missed": {"perturbation": Perturbation(
        PerturbationOptions(kind="cube", stage="grasp", delay_s=0.3, distance=0.05), CONTROL_HZ)},
    "docked": {"perturbation": Perturbation(
        PerturbationOptions(kind="base", stage="dock", delay_s=0.0, distance=0.04, duration_s=0.3), CONTROL_HZ)},
}
for name, options in runs.items():
    monitor = EpisodeMonitor(MeasureOptions(), CONTROL_HZ)
    log, success = record_rollout(task, 100, expert.commands(), monitor=monitor, **options)
    out[name] = {"success": success, "attempts": expert.attempts, "first_step": monitor.stages.first_step,
                 "qpos": log.array("arm", "qpos").tolist(), "command": log.array("command", "arm").tolist(),
                 "dock_step": monitor.dock_step, "applied_at_s": options["perturbation"].record()["applied_at_s"]
                 if "perturbation" in options else None,
                 "cube_moves": options["perturbation"].steps_applied if "perturbation" in options else 0}
task.close()
print(json.dumps(out))
"""


def test_recorded_noise_a_lost_grasp_and_a_push_at_docking_show_the_expert_recovering(tmp_path):
    runs = json.loads(python("-c", RECOVERY, cwd=tmp_path))
    clean, noisy, missed, docked = runs["clean"], runs["noisy"], runs["missed"], runs["docked"]
    assert clean["success"] and clean["attempts"] == 1
    # Noise moves the arm off the clean path; the log keeps the commands the expert gave, which the
    # measured joints then follow less closely (by 0.005 rad on average here).
    assert noisy["success"] and noisy["attempts"] == 1
    steps = min(len(clean["qpos"]), len(noisy["qpos"]))
    assert np.abs(np.subtract(clean["qpos"][:steps], noisy["qpos"][:steps])).max() > 0.01
    tracking = {name: np.abs(np.subtract(runs[name]["qpos"][1:], runs[name]["command"])).mean() for name in runs}
    assert tracking["noisy"] - tracking["clean"] > 0.003
    # The cube is taken from the gripper once: the expert lets go, grasps again and still succeeds.
    assert missed["cube_moves"] == 1
    assert missed["success"] and missed["attempts"] == 2
    assert len(missed["qpos"]) > len(clean["qpos"]) + 3 * 30
    grasp, transport = missed["first_step"][1:3]
    assert transport - grasp > clean["first_step"][2] - clean["first_step"][1] + 3 * 30
    # A push at docking starts when the base stops in reach, some time after it first came in reach,
    # and the docking time is the same as the clean episode's: the push comes after it.
    assert docked["dock_step"] == clean["dock_step"] > clean["first_step"][0]
    assert docked["applied_at_s"] == docked["dock_step"] / 30


def test_several_perturbations_are_shared_out_between_the_perturbed_episodes_by_seed():
    on_the_way = PerturbationOptions(kind="base", delay_s=0.5)
    docked = PerturbationOptions(kind="base", delay_s=1.2, distance=0.04)
    seeds = range(100, 140)
    chosen = [chosen_perturbation(seed, [on_the_way, docked]) for seed in seeds]
    assert chosen == [chosen_perturbation(seed, [on_the_way, docked]) for seed in seeds]
    assert 10 <= chosen.count(docked) <= 30 and chosen.count(on_the_way) + chosen.count(docked) == len(seeds)
    # One perturbation alone is every perturbed episode's, as before there could be several.
    assert all(chosen_perturbation(seed, [docked]) is docked for seed in seeds)
