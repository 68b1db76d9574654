"""The deployment benchmark's schedule: when the next chunk starts and how far RTC guides, per checkpoint."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from lerobot_decowam.configuration_decowam import DecowamConfig

from .scripts import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "realtime_chunking.py"


@pytest.fixture(scope="module")
def bench():
    return load_script(SCRIPT, "realtime_chunking_bench")


def saved(tmp_path: Path, **fields) -> Path:
    """A `pretrained_model` folder's config, written as training saves it."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    DecowamConfig(preset="tiny", **fields)._save_pretrained(tmp_path)
    return tmp_path


@pytest.mark.parametrize(
    ("horizon", "steps", "latency", "threshold", "guided"),
    [(48, 8, 1.3, 40, 32), (24, 8, 0.14, 16, 16), (24, 4, 0.0, 20, 16), (24, 8, 1.3, 21, 16), (24, 8, 2.0, 24, 16)],
)
def test_the_next_chunk_starts_as_lerobot_eval_replans_or_before_the_latency_empties_the_queue(
    bench, tmp_path, horizon, steps, latency, threshold, guided
):
    checkpoint = saved(tmp_path, action_horizon=horizon, n_action_steps=steps)
    assert bench.mode_flags(checkpoint, "sync", latency) == ["--inference.type=sync"]
    rtc = bench.mode_flags(checkpoint, "rtc", latency)
    assert f"--inference.queue_threshold={threshold}" in rtc
    assert f"--inference.rtc.execution_horizon={guided}" in rtc
    assert bench.mode_flags(checkpoint, "naive", latency) == [*rtc, "--inference.rtc.max_guidance_weight=1e-9"]


@pytest.mark.parametrize(("latency", "beyond", "guided"), [(0.65, 2, 12), (0.18, 2, 5), (1.3, 8, 24), (0.0, 4, 4)])
def test_rtc_can_guide_only_the_delay_and_a_few_actions_beyond_it(bench, tmp_path, latency, beyond, guided):
    checkpoint = saved(tmp_path, action_horizon=24, n_action_steps=8)
    rtc = bench.mode_flags(checkpoint, "rtc", latency, bench.AsyncOptions(beyond_delay=beyond))
    assert f"--inference.rtc.execution_horizon={guided}" in rtc  # ceil(latency x 15) + beyond, at most the chunk
    assert rtc[:2] == bench.mode_flags(checkpoint, "rtc", latency)[:2]  # when the next chunk starts is unchanged


def test_rtc_held_more_loosely_to_the_previous_chunk_changes_only_the_rtc_mode(bench, tmp_path):
    checkpoint = saved(tmp_path, action_horizon=24, n_action_steps=8)
    loose = bench.AsyncOptions(max_weight=2.0)
    rtc = bench.mode_flags(checkpoint, "rtc", 0.65, loose)
    assert rtc == [*bench.mode_flags(checkpoint, "rtc", 0.65), "--inference.rtc.max_guidance_weight=2"]
    # Naive switching stays unguided and synchronous execution unchanged.
    assert bench.mode_flags(checkpoint, "naive", 0.65, loose) == bench.mode_flags(checkpoint, "naive", 0.65)
    assert bench.mode_flags(checkpoint, "sync", 0.65, loose) == ["--inference.type=sync"]


def test_naive_switching_gives_a_checkpoint_trained_for_delay_no_actions(bench, tmp_path):
    plain = bench.mode_flags(saved(tmp_path / "plain", action_horizon=24, n_action_steps=8), "naive", 0.65)
    checkpoint = saved(tmp_path / "prefix", action_horizon=24, n_action_steps=8, executed_prefix_max=12)
    assert bench.mode_flags(checkpoint, "naive", 0.65) == [*plain, "--policy.executed_prefix_max=0"]
    # RTC gives it the delayed actions, which the policy does in place of guidance.
    assert bench.mode_flags(checkpoint, "rtc", 0.65) == plain[:-1]


def test_lerobot_queue_rule_applies_to_both_asynchronous_modes_and_keeps_their_episodes_apart(bench, tmp_path):
    checkpoint = saved(tmp_path, action_horizon=24, n_action_steps=8)
    lerobot = bench.AsyncOptions(lerobot_queue=True)
    for mode in ("naive", "rtc"):
        flags = bench.mode_flags(checkpoint, mode, 0.65, lerobot)
        assert "--policy.rtc_skip_executed_only=false" in flags
        assert sorted(flags) == sorted(
            [*bench.mode_flags(checkpoint, mode, 0.65), "--policy.rtc_skip_executed_only=false"]
        )
        assert bench.mode_folder(tmp_path, mode, "0.65", lerobot) == tmp_path / f"{mode}_0.65_lerobotqueue"
    assert bench.mode_flags(checkpoint, "sync", 0.65, lerobot) == ["--inference.type=sync"]
    assert bench.mode_folder(tmp_path, "sync", "0.65", lerobot) == tmp_path / "sync_0.65"


def test_channels_left_unguided_change_only_the_rtc_mode_and_keep_its_episodes_apart(bench, tmp_path):
    checkpoint = saved(tmp_path, action_horizon=24, n_action_steps=8)
    base = bench.AsyncOptions(unguided=(7, 8, 9))
    rtc = bench.mode_flags(checkpoint, "rtc", 0.65, base)
    assert rtc == [*bench.mode_flags(checkpoint, "rtc", 0.65), "--policy.rtc_unguided_channels=[7,8,9]"]
    assert bench.mode_flags(checkpoint, "naive", 0.65, base) == bench.mode_flags(checkpoint, "naive", 0.65)
    assert bench.mode_folder(tmp_path, "rtc", "0.65", base) == tmp_path / "rtc_0.65_unguided7x8x9"
    assert bench.mode_folder(tmp_path, "naive", "0.65", base) == tmp_path / "naive_0.65"
    assert bench._channels("7,8,9") == (7, 8, 9)
    with pytest.raises(argparse.ArgumentTypeError, match="expected action channels such as 7,8,9, got 'base'"):
        bench._channels("base")


def test_each_guidance_variant_keeps_its_episodes_apart_from_the_default_guidance(bench, tmp_path):
    beyond2, weight2 = bench.AsyncOptions(beyond_delay=2), bench.AsyncOptions(max_weight=2.0)
    assert bench.mode_folder(tmp_path, "rtc", "0.65") == tmp_path / "rtc_0.65"
    assert bench.mode_folder(tmp_path, "rtc", "0.65", beyond2) == tmp_path / "rtc_0.65_beyond2"
    beyond0 = bench.AsyncOptions(beyond_delay=0)
    assert bench.mode_folder(tmp_path, "naive", "0.18", beyond0) == tmp_path / "naive_0.18_beyond0"
    assert bench.mode_folder(tmp_path, "sync", "0.65", beyond2) == tmp_path / "sync_0.65"  # unguided either way
    assert bench.mode_folder(tmp_path, "rtc", "0.65", weight2) == tmp_path / "rtc_0.65_weight2"
    # Naive switching has no guidance weight to vary: its episodes are the default's.
    assert bench.mode_folder(tmp_path, "naive", "0.65", weight2) == tmp_path / "naive_0.65"
    both = bench.AsyncOptions(beyond_delay=2, max_weight=0.5)
    assert bench.mode_folder(tmp_path, "rtc", "0.65", both) == tmp_path / "rtc_0.65_beyond2_weight0.5"


def test_a_checkpoint_that_executes_its_whole_chunk_or_is_no_checkpoint_is_one_sentence_when_asynchronous(
    bench, tmp_path
):
    with pytest.raises(SystemExit, match=r"executes 24 of its 24 actions per chunk; asynchronous modes need fewer"):
        bench.mode_flags(saved(tmp_path / "whole", action_horizon=24, n_action_steps=24), "rtc")
    with pytest.raises(SystemExit, match=r"has no config.json; expected a DECOWAM `pretrained_model` folder"):
        bench.mode_flags(tmp_path / "missing", "naive")
    whole = saved(tmp_path / "synchronous", action_horizon=24, n_action_steps=24)
    assert bench.mode_flags(whole, "sync") == ["--inference.type=sync"]  # runs synchronously all the same


def test_each_named_section_has_its_own_markers(bench):
    assert bench.markers("") == ("<!-- realtime-chunking:begin -->", "<!-- realtime-chunking:end -->")
    begin, end = bench.markers("short-stage2")
    assert begin == "<!-- realtime-chunking:short-stage2:begin -->" and end.endswith(":short-stage2:end -->")


def test_each_latency_runs_the_modes_it_names_and_a_wrong_item_is_one_sentence(bench):
    assert bench.latency_modes("0:sync,1.3") == [("0", ["sync"]), ("1.3", ["sync", "naive", "rtc"])]
    assert bench.latency_modes("measured:naive+rtc") == [("measured", ["naive", "rtc"])]
    for wrong in ("1.3:fast", "soon", "-1", ":sync"):
        with pytest.raises(SystemExit, match=rf"--latencies item '{re.escape(wrong)}' must be LATENCY or LATENCY:MODE"):
            bench.latency_modes(wrong)


def _record(stages: dict, docked: bool, drift: float | None, closure_z: float | None, success: bool) -> dict:
    """An episode record as the robot writes it, with only what the measures read."""
    commands = [[0.1 * t, *([0.01 * t] * 14)] for t in range(5)]
    return {
        "stage_times_s": {"approach": None, "grasp": None, "transport": None, "placement": None, **stages},
        "success": success,
        "docked": docked,
        "drift": {"grasp": [drift, 0.0]} if drift is not None else {},
        "first_closure_tcp_from_cube": None if closure_z is None else [0.0, 0.0, closure_z],
        "simulated_s": 0.5,
        "commands": commands,
    }


def test_what_the_episodes_reached_counts_and_takes_medians_over_those_that_have_them(bench):
    episodes = [
        bench.episode_measures(_record({"approach": 2.0, "grasp": 4.0}, True, 0.01, 0.03, True)),
        bench.episode_measures(_record({"approach": 3.0}, True, 0.09, 0.07, False)),
        # Never docked: its drift is no drift while grasping, and it has no closure.
        bench.episode_measures(_record({"approach": 5.0}, False, 0.5, None, False)),
        bench.episode_measures(_record({}, False, None, None, False)),
    ]
    row = bench.summarize(episodes)
    assert (row["approached"], row["grasped"], row["successes"]) == (3, 1, 1)
    assert row["dock_s"] == 3.0 and row["grasp_drift_m"] == pytest.approx(0.05)
    assert row["closure_height_m"] == pytest.approx(0.05)
    lines = bench.table({"0.18": {"rtc": row}}, bench.REACH_COLUMNS)
    assert lines[-1] == "| 0.18 | rtc | 3 | 1 | 1 | 3.0 | 0.050 | 0.050 |"
    empty = bench.summarize(episodes[3:])
    assert bench.table({"0.65": {"naive": empty}}, bench.REACH_COLUMNS)[-1] == "| 0.65 | naive | 0 | 0 | 0 |  |  |  |"


def test_rows_of_earlier_invocations_on_the_same_checkpoint_stay_and_are_replaced_by_new_ones(bench, tmp_path):
    run = {"checkpoint": "/ckpt", "task": "PickPlaceShort-v0", "time_scale": 0.25}
    earlier = {"0.00": {"sync": {"success": 0.5}}, "0.18": {"naive": {"success": 0.4}, "rtc": {"success": 0.2}}}
    (tmp_path / "results.json").write_text(json.dumps({**run, "results": earlier}))
    now = {"0.18": {"rtc": {"success": 0.3}}, "0.65": {"naive": {"success": 0.0}}}
    merged = bench.with_earlier_rows(tmp_path, {**run, "results": now})["results"]
    assert merged == {
        "0.00": {"sync": {"success": 0.5}},
        "0.18": {"naive": {"success": 0.4}, "rtc": {"success": 0.3}},
        "0.65": {"naive": {"success": 0.0}},
    }
    for other in ({"checkpoint": "/other"}, {"task": "PickPlaceNear-v0"}, {"time_scale": 0.5}):
        assert bench.with_earlier_rows(tmp_path, {**run, **other, "results": now})["results"] == now
    (tmp_path / "results.json").unlink()
    assert bench.with_earlier_rows(tmp_path, {**run, "results": now})["results"] == now
