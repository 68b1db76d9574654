"""The part writer's replacements for LeRobot internals: same results, no dropped frames."""

from __future__ import annotations

from pathlib import Path

import av
import numpy as np
import pytest
from lerobot.configs.video import DepthEncoderConfig
from lerobot.datasets.compute_stats import get_feature_stats

from lerobot_decowam.armdog.video_encoder import EpisodeVideoEncoder, uint8_image_stats
from lerobot_decowam.armdog.writer import plain_table_embedding

from .conftest import FAST_VIDEO


def test_uint8_image_stats_match_lerobot():
    rng = np.random.default_rng(0)
    images = rng.normal(120, 40, (20, 3, 30, 40)).clip(0, 255).astype(np.uint8)
    images[:, 2] = 77
    ours = uint8_image_stats(images)
    ref = get_feature_stats(images, axis=(0, 2, 3), keepdims=False)
    assert set(ours) == set(ref)
    np.testing.assert_array_equal(ours["count"], ref["count"])
    for key in ("min", "max", "q01", "q10", "q50", "q90", "q99"):
        np.testing.assert_allclose(ours[key], ref[key], rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ours["mean"], images.mean(axis=(0, 2, 3)), rtol=1e-9)
    np.testing.assert_allclose(ours["std"], images.std(axis=(0, 2, 3)), rtol=1e-9, atol=1e-9)


def test_episode_encoder_keeps_every_frame(tmp_path: Path):
    n = 40
    enc = EpisodeVideoEncoder(15, FAST_VIDEO.rgb_encoder(), DepthEncoderConfig(), None, queue_maxsize=2)
    enc.expect(n)
    enc.start_episode(["observation.images.head"], tmp_path)
    frames = [np.full((32, 40, 3), 4 * k, dtype=np.uint8) for k in range(n)]
    for frame in frames:
        enc.feed_frame("observation.images.head", frame)
    ((path, stats),) = enc.finish_episode().values()
    with av.open(str(path)) as container:
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(decoded) == n
    assert abs(int(decoded[-1].mean()) - 4 * (n - 1)) <= 3
    assert stats["count"][0] == n and stats["min"][0] == 0 and stats["max"][0] == 4 * (n - 1)


def test_episode_encoder_reports_a_failed_encoder(tmp_path: Path):
    enc = EpisodeVideoEncoder(15, FAST_VIDEO.rgb_encoder(), DepthEncoderConfig(), None, queue_maxsize=2)
    enc.start_episode(["observation.images.head"], tmp_path)
    with pytest.raises(
        RuntimeError, match=r"^video encoding of observation\.images\.head_streaming\.mp4 failed: "
    ) as info:
        for _ in range(50):  # odd sizes are rejected by yuv420p encoders
            enc.feed_frame("observation.images.head", np.zeros((31, 41, 3), dtype=np.uint8))
        enc.finish_episode()
    # The codec's own error, raised in the encoder thread, is the cause and ends the message.
    assert isinstance(info.value.__cause__, av.FFmpegError)
    assert str(info.value).endswith(str(info.value.__cause__))
    enc.cancel_episode()
    assert not list(tmp_path.iterdir())  # the episode's temporary video folder is gone


def test_plain_table_embedding_restores_lerobot():
    from lerobot.datasets import dataset_writer

    original = dataset_writer.embed_images
    with plain_table_embedding():
        assert dataset_writer.embed_images is not original
    assert dataset_writer.embed_images is original
