"""Alignment against analytic signals: interpolated values, held commands, the exact camera frame."""

from __future__ import annotations

import numpy as np
import pytest

from lerobot_decowam.armdog.align import hold_indices, interp_angles, interp_quaternions, make_grid
from lerobot_decowam.armdog.episode import EpisodeOptions, align_episode
from lerobot_decowam.armdog.schema import read_episode
from lerobot_decowam.armdog.synthetic import BASE_COMMAND_RATE, wrap_angle


def align(path, fps=15):
    ep = read_episode(path)
    try:
        return align_episode(ep, EpisodeOptions(repo_id="local/x", fps=fps))
    finally:
        ep.close()


def test_grid_is_uniform_over_the_common_coverage(make_episode):
    path, _ = make_episode(seconds=3.0, start_offsets={"camera": 0.21, "command": 0.05})
    grid, arrays, _, _ = align(path)
    assert grid[0] == pytest.approx(0.21)
    np.testing.assert_allclose(np.diff(grid), 1 / 15, rtol=0, atol=1e-12)
    assert grid[-1] <= 3.0 and arrays["observation.state"].shape == (len(grid), 14)


def test_measured_signals_are_interpolated(make_episode):
    path, sig = make_episode(seconds=3.0, imu=True, legs=True, base_pose=True, rates={"gripper": 47.0})
    grid, arrays, _, _ = align(path)
    state = arrays["observation.state"]
    # linear interpolation of these sinusoids at 47-200 Hz is within 1e-4 of the true value
    np.testing.assert_allclose(state[:, :6], sig.arm_qpos(grid), atol=1e-4)
    np.testing.assert_allclose(state[:, 6], sig.gripper(grid), atol=1e-3)
    np.testing.assert_allclose(state[:, 7:10], sig.base_velocity(grid), atol=1e-3)
    assert (state[:, 10:] == 0).all()
    np.testing.assert_allclose(arrays["observation.arm.qvel"], sig.arm_qvel(grid), atol=1e-3)
    np.testing.assert_allclose(arrays["observation.legs.qpos"], sig.legs_qpos(grid), atol=1e-3)
    np.testing.assert_allclose(arrays["observation.imu.orientation"], sig.imu_orientation(grid), atol=1e-4)
    np.testing.assert_allclose(arrays["observation.base.pose"], sig.base_pose(grid), atol=1e-3)
    np.testing.assert_allclose(np.linalg.norm(arrays["observation.imu.orientation"], axis=1), 1.0, atol=1e-6)


def test_commands_are_held_from_the_latest_at_or_before(make_episode):
    path, sig = make_episode(seconds=3.0, rates={"command": 20.0}, start_offsets={"command": 0.013})
    grid, arrays, _, stats = align(path)
    t_cmd = 0.013 + np.arange(100) / 20.0
    latest = t_cmd[np.searchsorted(t_cmd, grid + 1e-9, side="right") - 1]
    assert (latest <= grid + 1e-9).all()
    np.testing.assert_array_equal(arrays["action"][:, :6], sig.command_arm(latest).astype(np.float32))
    np.testing.assert_array_equal(arrays["action"][:, 6], sig.command_gripper(latest).astype(np.float32))
    # the base command repeats between its 4 Hz updates, exactly as recorded
    issued = np.floor(latest * BASE_COMMAND_RATE + 1e-9) / BASE_COMMAND_RATE
    np.testing.assert_array_equal(arrays["action"][:, 7:10], sig.base_velocity(issued).astype(np.float32))
    assert stats["streams"]["command"]["max_alignment_error_s"] == pytest.approx((grid - latest).max())


def test_camera_frame_is_the_latest_at_or_before_never_a_future_one(make_episode):
    # camera at 30 Hz starting 10 ms late: frame i at 0.01 + i / 30
    path, _ = make_episode(seconds=3.0, start_offsets={"camera": 0.01})
    grid, _, idx, stats = align(path)
    t_cam = 0.01 + np.arange(len(idx["head"]) * 3) / 30.0
    expected = np.floor((grid - 0.01) * 30.0 + 1e-6).astype(int)
    np.testing.assert_array_equal(idx["head"], expected)
    assert (t_cam[idx["head"]] <= grid + 1e-9).all() and (t_cam[idx["head"] + 1] > grid).all()
    assert stats["max_camera_staleness_s"]["head"] == pytest.approx((grid - t_cam[idx["head"]]).max())
    assert stats["max_camera_staleness_s"]["head"] < 1 / 30


def test_camera_frame_exactly_on_a_grid_time_is_chosen(make_episode):
    path, _ = make_episode(seconds=2.0)  # 30 Hz camera and 15 Hz grid share every other time
    _, _, idx, stats = align(path)
    np.testing.assert_array_equal(idx["head"], 2 * np.arange(len(idx["head"])))
    assert stats["max_camera_staleness_s"]["head"] == pytest.approx(0.0, abs=1e-9)


def test_wrapped_joint_interpolates_across_pi(make_episode):
    path, sig = make_episode(seconds=3.0, wrap_wrist=True, rates={"arm": 100.0})
    grid, arrays, _, _ = align(path)
    wrist = arrays["observation.state"][:, 5]
    diff = wrap_angle(wrist - sig.arm_qpos(grid)[:, 5])
    np.testing.assert_allclose(diff, 0.0, atol=1e-4)
    assert wrist.min() >= -np.pi and wrist.max() < np.pi


def test_interp_angles_and_quaternions_units():
    t = np.array([0.0, 1.0])
    q = np.array([[3.0], [-3.0]])  # 0.283 rad apart across the wrap, not 6 rad
    mid = interp_angles(t, q, np.array([0.5]))[0, 0]
    assert abs(abs(mid) - np.pi) < 1e-9
    quats = np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]])  # the same rotation with opposite signs
    out = interp_quaternions(t, quats, np.array([0.5]))
    np.testing.assert_allclose(np.abs(out), [[0, 0, 0, 1.0]])


def test_hold_indices_and_grid_edges():
    t = np.array([0.0, 0.1, 0.2])
    np.testing.assert_array_equal(hold_indices(t, np.array([-0.01, 0.0, 0.0999, 0.1, 0.25])), [-1, 0, 0, 1, 2])
    assert len(make_grid(0.0, 1.0, 15)) == 16 and len(make_grid(1.0, 0.5, 15)) == 0


def test_frame_reader_restores_colour_order_for_raw_and_jpeg(make_episode):
    from lerobot_decowam.armdog.frames import FrameReader
    from lerobot_decowam.armdog.synthetic import Signals, decode_frame_index, render_frame

    sig = Signals(0)
    expected = render_frame(7, 7 / 30, sig, (48, 64))
    for i, kwargs in enumerate([{"bgr": True}, {"jpeg": True}, {"jpeg": True, "bgr": True}]):
        path, _ = make_episode(f"t/ep{i}.hdf5", camera_shape=(48, 64), **kwargs)
        ep = read_episode(path)
        frame = FrameReader(ep.cameras["head"], None).get(7)
        small = FrameReader(ep.cameras["head"], (24, 32)).get(7)
        ep.close()
        assert decode_frame_index(frame) == 7 and small.shape == (24, 32, 3)
        tol = 0 if not kwargs.get("jpeg") else 40
        assert np.abs(frame.astype(int) - expected.astype(int)).mean() <= max(tol / 8, 0.0)
        square = np.all(expected == (250, 230, 40), axis=-1)
        assert frame[square][:, 0].mean() > frame[square][:, 2].mean() + 100  # yellow stays yellow, not cyan
