"""The optional `/object` stream: read strictly, carried as a feature, and put into the state's padding on request."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pandas as pd
import pytest

from lerobot_decowam.armdog.convert import convert
from lerobot_decowam.armdog.schema import Rejected, read_episode
from lerobot_decowam.armdog.writer import OBJECT_STATE_NAMES, STATE_NAMES

from .test_convert import read_jsonl


def add_object_stream(path, shape: tuple[int, ...] = (3,)) -> None:
    """Give a raw episode an `/object` group on its base clock, moving linearly: (t, 2t, -t)."""
    with h5py.File(path, "a") as f:
        t = f["base/t"][()]
        position = np.stack([t, 2 * t, -t], axis=1)[:, : shape[0]] if shape else t
        group = f.create_group("object")
        group.create_dataset("t", data=t)
        group.create_dataset("position", data=position.astype(np.float32))


def frames(root) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet"))], ignore_index=True)


def test_object_stream_is_an_optional_stream_of_the_layout(make_episode):
    path, _ = make_episode()
    add_object_stream(path)
    episode = read_episode(path)
    try:
        assert episode.layout(with_depth=False)["optional"] == ["object"]
        assert episode.numeric["object"].data["position"].shape == (len(episode.numeric["object"].t), 3)
    finally:
        episode.close()


def test_object_stream_of_another_width_is_a_schema_violation(make_episode):
    path, _ = make_episode()
    add_object_stream(path, shape=(2,))
    with pytest.raises(Rejected) as info:
        read_episode(path)
    assert info.value.reason == "schema" and "object/position" in info.value.detail and "'N', 3" in info.value.detail


def test_object_in_state_fills_the_padding_and_names_it(make_episode, fast_config):
    path, _ = make_episode()
    add_object_stream(path)
    plain = fast_config(output_root=fast_config().output_root.parent / "plain")
    assert convert(plain).converted == 1
    config = fast_config(object_in_state=True)
    assert convert(config).converted == 1

    info = json.loads((config.output_root / "meta" / "info.json").read_text())["features"]
    assert info["observation.state"]["names"] == STATE_NAMES[:10] + OBJECT_STATE_NAMES + STATE_NAMES[13:]
    assert info["action"]["names"] == STATE_NAMES  # the action keeps its padding
    with_object, without = frames(config.output_root), frames(plain.output_root)
    state = np.stack(with_object["observation.state"])
    carried = np.stack(with_object["observation.object.position"])
    assert np.array_equal(state[:, 10:13], carried)
    # The linear motion survives the alignment to the 15 Hz grid: one frame apart is 1/15 s.
    assert np.allclose(np.diff(state[:, 10]), 1 / 15, atol=1e-5)
    assert np.allclose(state[:, 11], 2 * state[:, 10], atol=1e-5) and np.allclose(state[:, 12], -state[:, 10])
    assert not state[:, 13].any()
    # Everything else is the plain conversion's: only the padding changed.
    plain_state = np.stack(without["observation.state"])
    assert np.array_equal(state[:, :10], plain_state[:, :10]) and not plain_state[:, 10:].any()
    assert np.array_equal(np.stack(with_object["action"]), np.stack(without["action"]))


def test_object_in_state_quarantines_an_episode_without_the_stream(make_episode, fast_config):
    make_episode("box_move/ep0.hdf5")
    config = fast_config(object_in_state=True)
    summary = convert(config)
    assert (summary.converted, summary.quarantined) == (0, 1)
    (record,) = read_jsonl(config.output_root / "meta" / "armdog" / "quarantine.jsonl")
    assert record["source"] == "box_move/ep0.hdf5" and record["reason"] == "missing_stream"
    assert record["detail"] == (
        "--object-in-state puts /object/position into state channels 10-12, but the episode has no /object group."
    )
