"""The strict reader: every schema violation is rejected with its reason code and a precise message."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from lerobot_decowam.armdog.schema import Rejected, read_episode, recording_fingerprint
from lerobot_decowam.armdog.synthetic import truncate_file


def rejected(path) -> Rejected:
    with pytest.raises(Rejected) as info:
        read_episode(path)
    return info.value


def test_valid_episode_reads_every_stream(make_episode):
    path, _ = make_episode(cameras=("head", "wrist"), legs=True, imu=True, base_pose=True, depth=True)
    ep = read_episode(path)
    try:
        assert set(ep.numeric) == {"arm", "gripper", "base", "command", "legs", "imu"}
        assert set(ep.cameras) == {"head", "wrist"} and ep.cameras["head"].shape == (32, 40)
        assert ep.layout(with_depth=True) == {
            "robot_type": "armdog",
            "cameras": {"head": [32, 40, "depth"], "wrist": [32, 40, "depth"]},
            "optional": ["base.pose", "imu", "legs"],
        }
        assert ep.instruction == "move the box to the left" and ep.episode_id == "ep0"
    finally:
        ep.close()


def test_jpeg_camera_reads_its_shape(make_episode):
    path, _ = make_episode(jpeg=True, camera_shape=(48, 64))
    ep = read_episode(path)
    assert ep.cameras["head"].encoding == "jpeg" and ep.cameras["head"].shape == (48, 64)
    ep.close()


def test_truncated_file_is_unreadable(make_episode):
    path, _ = make_episode()
    truncate_file(path, 0.4)
    err = rejected(path)
    assert err.reason == "unreadable" and "HDF5" in err.detail


def test_garbage_file_is_unreadable(raw_root):
    path = raw_root / "t" / "junk.hdf5"
    path.parent.mkdir()
    path.write_bytes(b"not an hdf5 file" * 100)
    err = rejected(path)
    assert err.reason == "unreadable" and err.detail.startswith("cannot open as HDF5 (")


def test_unknown_schema_version(make_episode):
    path, _ = make_episode(schema_version=2)
    err = rejected(path)
    assert err.reason == "schema" and "schema_version is 2; expected 1" in err.detail


def test_wrong_dtype(make_episode):
    path, _ = make_episode(dtype_overrides={"arm/qpos": np.float64})
    err = rejected(path)
    assert err.reason == "schema" and "/arm/qpos has dtype float64; expected float32" in err.detail


def test_wrong_shape(make_episode):
    path, _ = make_episode(
        omit=("gripper/position",), extra_datasets={"gripper/position": np.zeros((126, 2), np.float32)}
    )
    err = rejected(path)
    assert err.reason == "schema" and "/gripper/position has shape (126, 2)" in err.detail


def test_length_mismatch(make_episode):
    path, _ = make_episode(omit=("gripper/position",), extra_datasets={"gripper/position": np.zeros(10, np.float32)})
    err = rejected(path)
    assert err.reason == "schema" and "10 samples but its t has" in err.detail


def test_unknown_dataset_is_reported_not_dropped(make_episode):
    path, _ = make_episode(extra_datasets={"arm/temperature": np.zeros((10, 6), np.float32)})
    err = rejected(path)
    assert err.reason == "schema" and "temperature" in err.detail


def test_unknown_root_attribute(make_episode):
    path, _ = make_episode()
    with h5py.File(path, "a") as f:
        f.attrs["operator"] = "x"
    err = rejected(path)
    assert err.reason == "schema" and "operator" in err.detail


@pytest.mark.parametrize("instruction", [None, "   "], ids=["missing", "blank"])
def test_missing_instruction(make_episode, instruction):
    path, _ = make_episode()
    with h5py.File(path, "a") as f:
        if instruction is None:
            del f.attrs["instruction"]
        else:
            f.attrs["instruction"] = instruction
    err = rejected(path)
    assert err.reason == "schema" and "root attribute instruction is missing or empty" in err.detail


@pytest.mark.parametrize(
    "omit, expected",
    [
        (("gripper",), "required group /gripper is missing"),
        (("arm/qvel",), "group /arm lacks dataset(s) ['qvel']"),
        (("command/base_velocity",), "group /command lacks dataset(s) ['base_velocity']"),
        (("base/velocity",), "group /base lacks dataset(s) ['velocity']"),
        (("camera/head",), "no camera group"),
    ],
)
def test_missing_stream(make_episode, omit, expected):
    path, _ = make_episode(omit=omit)
    err = rejected(path)
    assert err.reason == "missing_stream" and expected in err.detail


def test_fingerprint_ignores_name_and_attributes(make_episode):
    a, _ = make_episode("t/a.hdf5", seed=3, episode_id="a")
    b, _ = make_episode("t/b.hdf5", seed=3, episode_id="b")
    c, _ = make_episode("t/c.hdf5", seed=4)
    prints = []
    for p in (a, b, c):
        ep = read_episode(p)
        prints.append(recording_fingerprint(ep))
        ep.close()
    assert prints[0] == prints[1] != prints[2]


def fingerprint(path) -> str:
    ep = read_episode(path)
    try:
        return recording_fingerprint(ep)
    finally:
        ep.close()


@pytest.mark.parametrize(
    "dataset, index, counts",
    [
        ("command/base_velocity", (5, 0), True),  # one commanded value
        ("gripper/position", (7,), True),  # one measured value
        ("arm/t", (3,), True),  # one sample time
        ("camera/head/t", (2,), True),  # one camera frame time
        ("camera/head/rgb", (2, 0, 0, 0), False),  # pixels are left out
    ],
)
def test_fingerprint_follows_every_stream_value_and_clock(make_episode, dataset, index, counts):
    original, _ = make_episode("t/a.hdf5", seed=3)
    changed, _ = make_episode("t/b.hdf5", seed=3)
    with h5py.File(changed, "a") as f:
        values = f[dataset][()]
        values[index] = values[index] + (1 if values.dtype == np.uint8 else 1e-3)
        f[dataset][...] = values
    assert (fingerprint(changed) != fingerprint(original)) is counts
