"""The replanning expert under the robustness perturbations, evaluated like a policy (the tables' ceiling row)."""

from __future__ import annotations

import json

import pytest

from lerobot_decowam.sim.legged.expert_eval import main
from lerobot_decowam.sim.legged.progress import main as progress_main

SEED = 1000


def expert_eval(output, *env_args):
    assert main(["--output", str(output), "--episodes", "1", "--seed", str(SEED), *env_args]) == 0
    info = json.loads((output / "eval_info.json").read_text())
    record = json.loads((output / "episodes" / f"seed_{SEED:06d}.json").read_text())
    return info, record


def test_the_expert_recovers_from_a_push_while_grasping_and_from_losing_the_cube(tmp_path, capsys):
    task = "--env.task=PickPlaceShort-v0 --env.episode_length=450".split()
    _, nominal = expert_eval(tmp_path / "nominal", *task)
    assert nominal["success"] and nominal["docked"] and nominal["coordinated"]
    # Where it docked: the cube about 0.85-0.88 m ahead (the layout's docking distance), square to it.
    ahead, side, heading = nominal["dock_offset"]
    assert 0.84 < ahead < 0.89 and abs(side) < 0.01 and abs(heading) < 0.02
    # It closes once, with its gripper's centre on the cube across the table, a few mm above its centre.
    assert nominal["closures"] == 1
    across_ahead, across_side, above = nominal["first_closure_tcp_from_cube"]
    assert abs(across_ahead) < 0.01 and abs(across_side) < 0.01 and 0.0 < above < 0.04
    assert nominal["first_closure_time_s"] < nominal["stage_times_s"]["grasp"]
    # It holds the cube from the grasp until it lowers it onto the target, 15-25 cm away on this variant.
    carry = nominal["carry"]
    assert nominal["stage_times_s"]["transport"] < carry["hold_lost_s"] <= nominal["stage_times_s"]["placement"]
    assert carry["held_s"] == pytest.approx(carry["hold_lost_s"] - nominal["stage_times_s"]["grasp"])
    assert 0.12 < carry["carried_m"] < 0.25

    # Pushed 10 cm while it lifts the cube: the grasp fails, it lets go, docks again and succeeds later.
    push = ["--env.perturbation.kind=base", "--env.perturbation.stage=grasp"]
    info, pushed = expert_eval(tmp_path / "pushed", *task, *push)
    assert info["per_task"][0]["metrics"]["successes"] == [True]
    assert pushed["perturbation"]["applied_at_s"] == pytest.approx(pushed["stage_times_s"]["grasp"] + 0.5, abs=0.04)
    assert pushed["completion_time_s"] > nominal["completion_time_s"] + 3
    assert pushed["closures"] == 2  # its second grasp
    # The pushed grasp loses the cube before any transport, at the push, and carries it nowhere.
    assert pushed["carry"]["hold_lost_s"] < pushed["stage_times_s"]["transport"]
    assert pushed["carry"]["hold_lost_s"] == pytest.approx(pushed["perturbation"]["applied_at_s"], abs=0.5)
    assert pushed["carry"]["carried_m"] < 0.05

    # The cube taken from the gripper during the carry: it picks it up again where it was put back.
    _, knocked = expert_eval(tmp_path / "knocked", *task, "--env.perturbation.kind=cube")
    assert knocked["success"] and knocked["perturbation"]["applied_at_s"] > knocked["stage_times_s"]["transport"]
    assert knocked["carry"]["hold_lost_s"] == pytest.approx(knocked["perturbation"]["applied_at_s"], abs=0.1)
    assert knocked["completion_time_s"] > nominal["completion_time_s"] + 3

    out = tmp_path / "tables"
    evals = [f"--eval=expert={tmp_path / name / 'eval_info.json'}" for name in ("nominal", "pushed", "knocked")]
    assert progress_main([*evals, "--output", str(out)]) == 0
    tables = json.loads((out / "measures.json").read_text())
    assert tables["table_vii_b"]["expert"] == {"BD-SR": 100.0, "WBCM-SR": 100.0, "BDP-SR": 100.0, "AR-SR": 100.0}
    assert tables["episodes"]["expert"] == {"none": 1, "base": 1, "cube": 1}
    # The docking pose is that of the unperturbed episode alone.
    assert tables["docking"]["expert"]["docked"] == 1
    assert tables["docking"]["expert"]["ahead_m"] == pytest.approx(ahead)
    assert tables["docking"]["expert"]["ahead_sd_m"] == 0.0
    closure = tables["first_closure"]["expert"]
    assert closure["closed"] == 1 and closure["near_pct"] == 100.0 and closure["near_lifted_pct"] == 100.0
    assert closure["above_mm"] == pytest.approx(1000 * above)
    # One docked closure cannot show how much of a docking error the arm makes up, but is plotted.
    assert tables["reach"]["expert"] == {"episodes": 1, "ahead_pct": None, "side_pct": None}
    assert (out / "reach.png").stat().st_size > 0
    assert sum(side["episodes"] for side in tables["approach_by_start"]["expert"].values()) == 1
    text = (out / "measures.md").read_text()
    assert "Docking pose" in text and "First closure of the gripper" in text
    assert "| expert | 100.0 | 100.0 | 100.0 | 100.0 | 1 / 1 / 1 |" in text  # each rate with the episodes it counts
    capsys.readouterr()
    # A record whose variant this version does not know is one sentence, not a traceback.
    path = tmp_path / "nominal" / "episodes" / f"seed_{SEED:06d}.json"
    path.write_text(json.dumps({**nominal, "variant": "far"}))
    assert progress_main([evals[0], "--output", str(tmp_path / "unknown")]) == 2
    assert "has variant 'far'; expected one of" in capsys.readouterr().err


def test_env_options_are_checked_as_lerobot_eval_checks_them(tmp_path, capsys):
    assert main(["--output", str(tmp_path), "--env.perturbation.kind=push"]) == 2
    assert "perturbation kind must be one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--output", str(tmp_path), "--policy.path=x"])
    assert "env options are given as --env.NAME=VALUE" in capsys.readouterr().err
