"""The closed-loop measures and perturbations as predicates, fed by hand (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_decowam.sim.legged.approach import SIDE_M, approach_by_side, start_side
from lerobot_decowam.sim.legged.errors import SimOptionError
from lerobot_decowam.sim.legged.layout import VARIANTS, sample_layout
from lerobot_decowam.sim.legged.measures import EpisodeMonitor, MeasureOptions, cube_from_base, in_reach
from lerobot_decowam.sim.legged.perturbation import Perturbation, PerturbationOptions
from lerobot_decowam.sim.legged.progress import STAGES
from lerobot_decowam.sim.legged.reach import made_up, reach_points
from lerobot_decowam.sim.legged.robustness import (
    approach_lines,
    carry_lines,
    carry_outcomes,
    grasp_attempts,
    reach_lines,
)

OPTIONS = MeasureOptions()
STILL, MOVING = np.zeros(3), np.array([0.2, 0.0, 0.0])
# Each stage's conditions holding alone, with those of the stages before it.
NONE, APPROACH, GRASP, TRANSPORT, PLACEMENT, SUCCESS = ([True] * k + [False] * (5 - k) for k in range(6))


def test_the_reach_region_is_ahead_of_the_base_within_its_tolerances():
    cube = np.array([0.0, 0.0])
    assert in_reach(np.array([-0.86, 0.0, 0.0]), cube, OPTIONS)  # where the expert docks
    assert not in_reach(np.array([-1.2, 0.0, 0.0]), cube, OPTIONS)  # too far behind
    assert not in_reach(np.array([-0.7, 0.0, 0.0]), cube, OPTIONS)  # too close
    assert not in_reach(np.array([-0.86, 0.12, 0.0]), cube, OPTIONS)  # beside, not ahead
    assert not in_reach(np.array([-0.86, 0.0, 0.5]), cube, OPTIONS)  # turned away
    # The same geometry rotated: a base facing +y with the cube ahead of it.
    assert in_reach(np.array([0.0, -0.86, np.pi / 2]), cube, OPTIONS)
    assert not in_reach(np.array([0.0, -0.86, 0.0]), cube, OPTIONS)
    # The cube 5 cm to the base's left: a positive side offset, and the base turned right of its bearing.
    ahead, side, heading = cube_from_base(np.array([-0.86, -0.05, 0.0]), cube)
    assert (ahead, side) == pytest.approx((0.86, 0.05)) and heading == pytest.approx(-np.arctan2(0.05, 0.86))
    assert cube_from_base(np.array([0.0, -0.86, np.pi / 2]), cube) == pytest.approx((0.86, 0.0, 0.0))


CUBE = np.zeros(2)  # the cube at the world origin


def feed(monitor, steps):
    for conditions, base, velocity in steps:
        monitor.update(conditions, np.asarray(base, dtype=float), velocity, CUBE)


def test_an_orderly_episode_docks_keeps_still_and_counts_as_coordinated():
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    at_dock = [-0.86, 0.0, 0.0]
    feed(monitor, [
        (NONE, [-1.2, 0.0, 0.0], MOVING),
        (APPROACH, at_dock, MOVING),  # in reach while driving: approached, not docked
        (APPROACH, at_dock, STILL),  # docked at step 2
        (APPROACH, [-0.85, 0.005, 0.0], STILL),  # 1.1 cm of drift while the arm works
        (GRASP, [-0.85, 0.005, 0.0], STILL),
        (TRANSPORT, [-0.86, 0.1, 0.0], MOVING),  # the base carries the cube: no bound
        (PLACEMENT, [-0.86, 0.2, 0.0], STILL),
        (SUCCESS, [-0.86, 0.21, 0.0], STILL),
        (SUCCESS, [-0.5, 0.5, 0.0], MOVING),  # after success nothing counts
    ])  # fmt: skip
    record = monitor.record()
    assert record["success"] and record["docked"] and record["coordinated"]
    assert record["dock_time_s"] == pytest.approx(2 / 30)
    assert record["dock_offset"] == pytest.approx([0.86, 0.0, 0.0])  # where it stopped, not where it drifted
    assert list(record["stage_times_s"]) == list(STAGES)
    assert list(record["stage_times_s"].values()) == pytest.approx([step / 30 for step in (1, 4, 5, 6, 7)])
    assert record["completion_time_s"] == pytest.approx(7 / 30)
    assert record["drift"]["grasp"][0] == pytest.approx(np.hypot(0.01, 0.005))
    assert record["drift"]["place"][0] == pytest.approx(0.01)


def test_base_motion_while_the_arm_grasps_fails_coordination_not_success():
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    feed(monitor, [
        (APPROACH, [-0.86, 0.0, 0.0], STILL),
        (APPROACH, [-0.86, 0.05, 0.0], MOVING),  # 5 cm of base motion before the grasp
        (GRASP, [-0.86, 0.05, 0.0], STILL),
        (TRANSPORT, [-0.86, 0.1, 0.0], MOVING),
        (PLACEMENT, [-0.86, 0.2, 0.0], STILL),
        (SUCCESS, [-0.86, 0.2, 0.0], STILL),
    ])  # fmt: skip
    record = monitor.record()
    assert record["success"] and record["docked"] and not record["coordinated"]
    assert record["drift"]["grasp"][0] == pytest.approx(0.05)


def test_a_grasp_without_stopping_is_no_docking_and_stages_only_count_in_order():
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    feed(monitor, [
        ([False, False, False, False, True], [-1.2, 0.0, 0.0], STILL),  # "placed and released" before anything
        (APPROACH, [-0.86, 0.0, 0.0], MOVING),
        (GRASP, [-0.86, 0.0, 0.0], MOVING),
        (GRASP, [-0.86, 0.0, 0.0], STILL),  # stopping after the grasp is no docking
    ])  # fmt: skip
    record = monitor.record()
    assert not record["success"] and record["completion_time_s"] is None
    assert not record["docked"] and not record["coordinated"] and record["dock_offset"] is None
    assert monitor.stages.reached == 2


def test_gripper_closures_are_counted_and_the_first_is_placed_in_the_bases_frame():
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    base = np.array([-0.86, 0.0, np.pi / 2])  # facing +y: ahead is world +y, its left is world -x
    cube = np.array([0.0, 0.0, 0.82])
    for opening, tcp in [
        (1.0, [0.0, -0.3, 1.0]),
        (0.8, [0.01, 0.02, 0.86]),  # closing, not closed yet
        (0.4, [0.01, 0.02, 0.85]),  # closed at step 2: 2 cm ahead, 1 cm to the right, 3 cm above
        (0.1, [0.05, 0.05, 0.85]),
        (0.6, [0.05, 0.05, 0.85]),  # hovering around the threshold is still the same closure
        (0.3, [0.05, 0.05, 0.85]),
        (0.9, [0.0, 0.0, 0.9]),  # opened again
        (0.2, [0.0, 0.0, 0.9]),  # and closed a second time
    ]:
        feed(monitor, [(APPROACH, base, STILL)])
        monitor.update_gripper(opening, np.array(tcp), cube, base)
    record = monitor.record()
    assert record["closures"] == 2
    assert record["first_closure_time_s"] == pytest.approx(2 / 30)
    assert record["first_closure_tcp_from_cube"] == pytest.approx([0.02, -0.01, 0.03])
    with pytest.raises(SimOptionError, match="closed_opening must be between 0 and 1"):
        MeasureOptions(closed_opening=1.0)


def test_first_closures_are_summarised_across_the_table_and_above_the_cube():
    def record(offset, grasped):
        return {"first_closure_tcp_from_cube": offset, "stage_times_s": {"grasp": 3.0 if grasped else None}}

    records = [
        record([0.001, 0.0, 0.03], grasped=False),  # on the cube, never lifted
        record([0.0, 0.012, 0.035], grasped=True),
        record([0.03, 0.04, 0.03], grasped=False),  # 5 cm off
        {"first_closure_tcp_from_cube": None, "stage_times_s": {"grasp": None}},  # never closed
    ]
    summary = grasp_attempts(records)
    assert summary["closed"] == 3
    assert summary["across_mm"] == pytest.approx(12.0) and summary["above_mm"] == pytest.approx(30.0)
    assert summary["near_pct"] == pytest.approx(200 / 3) and summary["near_lifted_pct"] == 50.0
    assert grasp_attempts(records[3:])["closed"] == 0


def test_the_share_of_the_docking_error_the_arm_makes_up_is_one_plus_the_slope_of_closure_on_dock():
    def record(dock, closure):
        return {"dock_offset": [*dock, 0.0], "first_closure_tcp_from_cube": [*closure, 0.04]}

    docks = [(0.85, -0.02), (0.86, 0.0), (0.87, 0.01), (0.88, 0.03)]
    # The arm replays one reach ahead (the closure lands as far past the cube as the base stopped
    # short of 0.87 m) and reaches for the cube across: none made up ahead, all of it to the side.
    replayed = [record(dock, (0.87 - dock[0], 0.002)) for dock in docks]
    assert made_up(replayed) == {"episodes": 4, "ahead_pct": pytest.approx(0.0, abs=1e-9),
                                 "side_pct": pytest.approx(100.0)}  # fmt: skip
    half = [record(dock, (0.5 * (0.87 - dock[0]), -0.5 * dock[1])) for dock in docks]
    assert made_up(half)["ahead_pct"] == pytest.approx(50.0) and made_up(half)["side_pct"] == pytest.approx(50.0)
    # Closures far from the cube, and episodes that never docked or closed, are not fitted.
    others = [record((0.86, 0.0), (0.0, 0.12)), {"dock_offset": None, "first_closure_tcp_from_cube": [0, 0, 0]},
              {"dock_offset": [0.86, 0.0, 0.0], "first_closure_tcp_from_cube": None}]  # fmt: skip
    assert reach_points(half + others).shape == (4, 5)
    # Docks that do not spread along an axis, or fewer than 3 episodes, leave nothing to fit.
    still = [record((0.86 + 0.01 * i, 0.0), (0.0, 0.0)) for i in range(3)]
    assert made_up(still)["side_pct"] is None and made_up(still)["ahead_pct"] == pytest.approx(100.0)
    assert made_up(replayed[:2]) == {"episodes": 2, "ahead_pct": None, "side_pct": None}
    assert reach_lines({"model": made_up(half)})[-1] == "| model | 4 | 50 | 50 |"
    assert reach_lines({"model": made_up([])}) == []


def test_approach_and_success_are_split_by_where_the_cube_started_across_the_table():
    def record(seed, approached, success=False, variant="short"):
        return {"seed": seed, "variant": variant, "stage_times_s": {"approach": 2.0 if approached else None},
                "success": success}  # fmt: skip

    seeds = range(1000, 1040)
    across = {}
    for seed in seeds:
        layout = sample_layout(np.random.default_rng(seed), VARIANTS["short"])
        across[seed] = layout.cube[1] - layout.base[1]
    # A base that reaches the cube only when it starts on the cube's right (the cube to its left).
    records = [record(seed, approached=across[seed] >= SIDE_M, success=across[seed] >= 0.1) for seed in seeds]
    rates = approach_by_side(records)
    lefts = sum(a >= SIDE_M for a in across.values())
    rights = sum(a <= -SIDE_M for a in across.values())
    assert lefts and rights and rates["left"]["episodes"] == lefts and rates["right"]["episodes"] == rights
    assert rates["left"]["approach_pct"] == 100.0 and rates["right"]["approach_pct"] == 0.0
    assert rates["ahead"]["approach_pct"] == 0.0 and rates["ahead"]["episodes"] == 40 - lefts - rights
    assert rates["left"]["success_pct"] == pytest.approx(100 * sum(a >= 0.1 for a in across.values()) / lefts)
    # The near variant starts within 2 cm of the cube's line: every episode is ahead, none to a side.
    assert {start_side(record(seed, True, variant="near")) for seed in seeds} == {"ahead"}
    empty = approach_by_side([record(1, True, variant="near")])
    assert empty["left"] == {"episodes": 0, "approach_pct": None, "success_pct": None}
    assert approach_lines({"m": empty})[-1] == "| m | 0 /  /  | 1 / 100 / 0 | 0 /  /  |"
    with pytest.raises(ValueError, match="variant 'far'; expected one of"):
        start_side(record(1, True, variant="far"))
    # An unseeded episode, or an older record without its variant, has no start to split by.
    unseeded = {**record(1, True), "seed": None}
    assert start_side(unseeded) is None and start_side({"seed": 3}) is None
    assert sum(side["episodes"] for side in approach_by_side([unseeded, *records[:3]]).values()) == 3


def test_the_carry_keeps_how_long_the_cube_was_held_and_how_far_it_moved_from_the_grasp():
    monitor = EpisodeMonitor(OPTIONS, control_hz=10)
    base = np.array([-0.86, 0.0, 0.0])
    # Held from step 1 (the grasp) to step 3 while carried 4 cm, then dropped at step 4; the cube's
    # moves after the hold was lost (it rolls, or is held again) are not carried.
    for conditions, cube_y in [(APPROACH, 0.0), (GRASP, 0.01), (GRASP, 0.03), (GRASP, 0.05), (APPROACH, 0.06),
                               (GRASP, 0.2)]:  # fmt: skip
        monitor.update(conditions, base, STILL, np.array([0.0, cube_y]))
    carry = monitor.record()["carry"]
    assert carry["hold_lost_s"] == pytest.approx(0.4) and carry["held_s"] == pytest.approx(0.3)
    assert carry["carried_m"] == pytest.approx(0.04)
    # Never grasped: no carry; grasped and held to the end: no loss, held until the last step.
    monitor.reset()
    feed(monitor, [(APPROACH, base, STILL)] * 3)
    assert monitor.record()["carry"] is None
    feed(monitor, [(GRASP, base, STILL)] * 2)
    assert monitor.record()["carry"] == {"hold_lost_s": None, "held_s": pytest.approx(0.2), "carried_m": 0.0}


def test_what_followed_the_grasps_is_counted_per_outcome():
    def record(transport_s, lost_s, held_s, carried_m):
        carry = {"hold_lost_s": lost_s, "held_s": held_s, "carried_m": carried_m}
        return {"stage_times_s": {"grasp": 3.0, "transport": transport_s}, "carry": carry}

    records = [
        record(4.0, 7.0, 4.0, 0.2),  # carried and set down: transported
        record(None, 4.0, 1.0, 0.01),  # dropped after 1 s
        record(None, 5.0, 2.0, 0.03),  # dropped after 2 s
        record(None, None, 6.0, 0.002),  # held to the end, never carried
        {"stage_times_s": {"grasp": None, "transport": None}, "carry": None},  # never grasped
        {"stage_times_s": {"grasp": None}},  # an older record without the field
    ]
    summary = carry_outcomes(records)
    assert summary == {"grasped": 4, "transported": 1, "lost": 2, "held_to_end": 1,
                       "lost_after_s": 1.5, "carried_mm": pytest.approx(10.0)}  # fmt: skip
    assert carry_lines({"model": summary})[-1] == "| model | 4 | 1 | 2 | 1.5 | 1 | 10 |"
    assert carry_outcomes(records[4:])["grasped"] == 0 and carry_lines({"model": carry_outcomes([])}) == []


def test_perturbations_are_seeded_start_at_their_trigger_and_spread_the_push():
    options = PerturbationOptions(kind="base", stage="grasp", delay_s=0.5, distance=0.1, yaw=0.15, duration_s=0.4)
    a, b, c = (Perturbation(options, control_hz=30) for _ in range(3))
    a.reset(5), b.reset(5), c.reset(6)
    assert np.array_equal(a.direction, b.direction) and not np.array_equal(a.direction, c.direction)
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    feed(monitor, [(APPROACH, [-0.86, 0.0, 0.0], STILL)] * 40)
    a.arm(monitor)
    assert a.start_step is None and a.base_increment(100) is None  # not triggered yet
    feed(monitor, [(GRASP, [-0.86, 0.0, 0.0], STILL)])  # the grasp at step 40
    a.arm(monitor)
    assert a.start_step == 40 + 15
    assert a.base_increment(54) is None
    pushes = [a.base_increment(step) for step in range(55, 80)]
    applied = np.array([p for p in pushes if p is not None])
    assert len(applied) == 12  # 0.4 s at 30 Hz
    total = applied.sum(axis=0)
    assert np.linalg.norm(total[:2]) == pytest.approx(0.1) and abs(total[2]) == pytest.approx(0.15)
    record = a.record()
    assert record["applied_at_s"] == pytest.approx(55 / 30) and record["kind"] == "base"


def test_the_cube_is_put_back_once_beside_its_start():
    perturbation = Perturbation(PerturbationOptions(kind="cube", stage="transport", delay_s=0.0, distance=0.1), 30)
    perturbation.reset(3)
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    feed(
        monitor,
        [
            (NONE, [-1.2, 0.0, 0.0], MOVING),
            (APPROACH, [-0.86, 0.0, 0.0], STILL),
            (TRANSPORT, [-0.86, 0.1, 0.0], MOVING),
        ],
    )
    perturbation.arm(monitor)
    assert perturbation.start_step == 2  # transport reached at step 2, no delay
    pose = perturbation.cube_pose(3, np.array([-0.15, 0.2]))
    assert pose[0] == -0.15 and abs(pose[1] - 0.2) == pytest.approx(0.1) and abs(pose[2]) <= np.pi / 4
    assert perturbation.cube_pose(4, np.array([-0.15, 0.2])) is None  # once


def test_a_push_at_docking_waits_for_the_base_to_stop_in_reach_not_for_the_approach():
    push = Perturbation(PerturbationOptions(kind="base", stage="dock", delay_s=0.1, distance=0.04), control_hz=30)
    push.reset(0)
    monitor = EpisodeMonitor(OPTIONS, control_hz=30)
    feed(monitor, [(NONE, [-1.2, 0.0, 0.0], MOVING)] + [(APPROACH, [-0.9, 0.0, 0.0], MOVING)] * 5)
    push.arm(monitor)
    assert monitor.trigger_step("approach") == 1 and push.start_step is None  # in reach, still driving
    feed(monitor, [(APPROACH, [-0.86, 0.0, 0.0], STILL)])  # stopped in reach at step 6: docked
    push.arm(monitor)
    assert monitor.trigger_step("dock") == 6 and push.start_step == 6 + 3
    assert monitor.trigger_step("start") == 0 and monitor.trigger_step("grasp") is None


def test_each_perturbation_starts_at_its_own_stage_unless_told():
    assert PerturbationOptions(kind="base").stage == "approach"
    assert PerturbationOptions(kind="cube").stage == "transport"
    assert PerturbationOptions(kind="cube", stage="grasp").stage == "grasp"


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (lambda: PerturbationOptions(kind="push"), "kind must be one of"),
        (lambda: PerturbationOptions(stage="success"), "stage must be one of"),
        (lambda: PerturbationOptions(stage="docked"), "stage must be one of"),
        (lambda: PerturbationOptions(distance=-0.1), "distance must not be negative"),
        (lambda: MeasureOptions(reach_min=1.0, reach_max=0.9), "reach_min < reach_max"),
        (lambda: MeasureOptions(drift=0.0), "drift must be positive"),
    ],
)
def test_mistaken_options_are_one_sentence(options, message):
    with pytest.raises(SimOptionError, match=message):
        options()
