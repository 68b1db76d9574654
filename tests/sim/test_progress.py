"""Stage progress of the closed-loop protocol, and its table from `lerobot-eval`'s eval_info.json."""

from __future__ import annotations

import json

import pytest

from lerobot_decowam.sim.legged.progress import STAGES, StageTracker, completion_rates, main, stages_reached


def test_a_stage_counts_only_after_the_stages_before_it():
    tracker = StageTracker()
    assert tracker.update([False, True, True, False, False]) == 0  # held without an approach: nothing yet
    assert tracker.update([True, False, False, False, False]) == 1
    assert tracker.update([True, True, True, False, False]) == 3  # several stages in one step
    assert tracker.update([False, False, False, False, False]) == 3  # progress is never lost
    assert tracker.update([False, False, False, True, True]) == 5
    assert tracker.first_step == [1, 2, 2, 4, 4] and tracker.fraction == 1.0
    tracker.reset()
    assert tracker.reached == 0 and tracker.first_step == [None] * 5
    with pytest.raises(ValueError, match="expected 5 stage conditions"):
        tracker.update([True])


def eval_info(max_rewards: list[float]) -> dict:
    """The shape of lerobot-eval's eval_info.json (LeRobot 0.6.1), one task."""
    metrics = {"sum_rewards": max_rewards, "max_rewards": max_rewards, "successes": [r == 1.0 for r in max_rewards]}
    return {"per_task": [{"task_group": "armdog_sim", "task_id": 0, "metrics": metrics}], "overall": {}}


def test_cumulative_rates_over_all_attempts():
    reached = stages_reached(eval_info([0.0, 0.2, 0.6, 1.0]))
    assert reached == [0, 1, 3, 5]
    assert completion_rates(reached) == {"approach": 75.0, "grasp": 50.0, "transport": 50.0, "placement": 25.0,
                                         "success": 25.0}  # fmt: skip
    with pytest.raises(ValueError, match="episode 1 of task armdog_sim/0 has max_reward 0.5, which is not a multiple"):
        stages_reached(eval_info([0.0, 0.5]))
    with pytest.raises(ValueError, match="no `per_task` records"):
        stages_reached({"overall": {}})


def test_cli_compares_models_and_rejects_a_foreign_file(tmp_path, capsys):
    (tmp_path / "a.json").write_text(json.dumps(eval_info([0.2, 0.4])))
    (tmp_path / "b.json").write_text(json.dumps(eval_info([1.0, 0.8])))
    out = tmp_path / "out"
    assert main(["--eval", f"A={tmp_path / 'a.json'}", "--eval", f"B={tmp_path / 'b.json'}", "--output", str(out)]) == 0
    assert "| B | 2 | 100.0 | 100.0 | 100.0 | 100.0 | 50.0 |" in (out / "stage_progress.md").read_text()
    record = json.loads((out / "stage_progress.json").read_text())
    assert record["episodes"] == {"A": 2, "B": 2} and record["rates"]["A"]["grasp"] == 50.0
    assert list(record["rates"]["A"]) == list(STAGES)
    assert (out / "stage_progress.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    capsys.readouterr()

    (tmp_path / "pusht.json").write_text(json.dumps(eval_info([0.37])))
    assert main(["--eval", f"pusht={tmp_path / 'pusht.json'}", "--output", str(tmp_path / "no")]) == 2
    error = capsys.readouterr().err
    assert "expected an `armdog_sim` evaluation" in error and error.count("\n") == 1
    assert main(["--eval", str(tmp_path / "a.json"), "--output", str(tmp_path / "no")]) == 2
    assert "must be NAME=PATH" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
