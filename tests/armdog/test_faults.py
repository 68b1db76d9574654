"""One test per fault class of the raw schema: repaired and logged, or quarantined with its reason."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_decowam.armdog.episode import EpisodeOptions, align_episode
from lerobot_decowam.armdog.faults import Thresholds
from lerobot_decowam.armdog.schema import Rejected, read_episode
from lerobot_decowam.armdog.synthetic import Backwards, Dropout, Freeze, NonFinite, RepeatSample, Trim


def align(path, **thresholds):
    ep = read_episode(path)
    try:
        return align_episode(ep, EpisodeOptions(repo_id="local/x", thresholds=Thresholds(**thresholds)))
    finally:
        ep.close()


def reject(path, **thresholds) -> Rejected:
    with pytest.raises(Rejected) as info:
        align(path, **thresholds)
    return info.value


def test_clean_episode_has_nothing_repaired(make_episode):
    path, _ = make_episode()
    _, _, _, stats = align(path)
    for s in stats["streams"].values():
        assert s["samples_dropped"] == 0 and s["frames_repaired"] == 0 and s["repairs"] == []
    assert stats["streams"]["arm"]["rate_hz"] == pytest.approx(200.0)
    assert stats["streams"]["camera/head"]["rate_hz"] == pytest.approx(30.0)


def test_short_sensor_gap_is_interpolated_and_logged(make_episode):
    path, sig = make_episode(faults=[Dropout("arm", at=1.0, length=0.15)])
    grid, arrays, _, stats = align(path)
    arm = stats["streams"]["arm"]
    assert arm["repairs"] == [{"start_s": pytest.approx(0.995), "end_s": pytest.approx(1.15), "kind": "gap"}]
    inside = (grid > 0.995) & (grid < 1.15)
    assert arm["frames_repaired"] == inside.sum() == 3  # grid times 1.0, 1.067, 1.133
    # inside the gap the value is the straight line between the samples around it
    t0, t1 = 0.995, 1.15
    q0, q1 = sig.arm_qpos(np.array([t0]))[0], sig.arm_qpos(np.array([t1]))[0]
    for g, row in zip(grid[inside], arrays["observation.state"][inside], strict=True):
        expected = q0 + (q1 - q0) * (g - t0) / (t1 - t0)
        np.testing.assert_allclose(row[:6], expected, atol=1e-5)
    assert arm["max_alignment_error_s"] == pytest.approx(max(min(g - t0, t1 - g) for g in grid[inside]))


def test_long_sensor_gap_is_a_dropout(make_episode):
    path, _ = make_episode(faults=[Dropout("gripper", at=1.0, length=0.5)])
    err = reject(path)
    assert err.reason == "dropout" and "/gripper has a gap of 0.520 s" in err.detail


def test_camera_dropout_is_held_then_bounded(make_episode):
    path, _ = make_episode(faults=[Dropout("camera/head", at=1.0, length=0.1)])
    grid, _, idx, stats = align(path)
    cam = stats["streams"]["camera/head"]
    assert cam["repairs"][0]["kind"] == "gap" and cam["frames_repaired"] == 2  # grid times 1.0 and 1.067
    assert stats["max_camera_staleness_s"]["head"] == pytest.approx(0.1)
    assert idx["head"][np.searchsorted(grid, 1.06)] == 29  # the frame at 0.967 s is held, never a later one
    err = reject(path, max_staleness_s=0.05)
    assert err.reason == "dropout" and "frame 0.100 s old at 1.067 s" in err.detail


def test_repeated_timestamp_is_dropped(make_episode):
    path, _ = make_episode(faults=[RepeatSample("command", at=1.0)])
    _, _, _, stats = align(path)
    cmd = stats["streams"]["command"]
    assert cmd["dropped_by_cause"]["repeated_timestamp"] == 1 and cmd["frames_repaired"] == 0


def test_frozen_stream_short_is_repaired_long_is_dropout(make_episode):
    path, _ = make_episode(sim=False, faults=[Freeze("arm", at=1.0, length=0.1)])
    _, _, _, stats = align(path)
    arm = stats["streams"]["arm"]
    assert arm["dropped_by_cause"]["frozen"] == 19 and arm["repairs"][0]["kind"] == "frozen"
    path, _ = make_episode("box_move/ep1.hdf5", sim=False, faults=[Freeze("camera/head", at=1.0, length=0.5)])
    err = reject(path)
    assert err.reason == "dropout" and "camera/head has a frozen run" in err.detail


def test_frozen_check_is_off_for_simulated_episodes(make_episode):
    path, _ = make_episode(sim=True, faults=[Freeze("arm", at=1.0, length=0.5)])
    _, _, _, stats = align(path)
    assert stats["streams"]["arm"]["dropped_by_cause"]["frozen"] == 0


def test_backwards_time_is_non_monotonic(make_episode):
    path, _ = make_episode(faults=[Backwards("camera/head", at=1.0, by=0.05)])
    err = reject(path)
    assert err.reason == "non_monotonic" and "/camera/head go backwards" in err.detail


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_short_nonfinite_burst_is_repaired(make_episode, value):
    path, sig = make_episode(faults=[NonFinite("base", at=1.0, length=0.05, value=value)])
    grid, arrays, _, stats = align(path)
    base = stats["streams"]["base"]
    assert base["dropped_by_cause"]["non_finite"] == 3 and base["repairs"][0]["kind"] == "non_finite"
    assert np.isfinite(arrays["observation.state"]).all()
    np.testing.assert_allclose(arrays["observation.state"][:, 7:10], sig.base_velocity(grid), atol=2e-3)


def test_long_nonfinite_burst_is_quarantined(make_episode):
    path, _ = make_episode(faults=[NonFinite("arm", at=1.0, length=0.3)])
    err = reject(path)
    assert err.reason == "non_finite" and "non-finite burst" in err.detail


def test_late_start_and_early_stop_trim_the_grid(make_episode):
    path, _ = make_episode(seconds=3.0, faults=[Trim("camera/head", start=0.5), Trim("arm", end=0.4)])
    grid, _, _, stats = align(path)
    assert grid[0] == pytest.approx(0.5) and grid[-1] <= 2.6
    assert stats["trimmed_start_s"] == pytest.approx(0.5) and stats["trimmed_end_s"] == pytest.approx(0.4, abs=0.01)


def test_too_short_overlap(make_episode):
    path, _ = make_episode(seconds=2.0, faults=[Trim("command", start=1.5)])
    err = reject(path)
    assert err.reason == "too_short" and "at least 1.000 s" in err.detail
