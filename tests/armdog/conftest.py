"""Fixtures of the ARMDOG converter tests: tiny synthetic raw episodes and a fast conversion."""

from __future__ import annotations

from pathlib import Path

import pytest

from lerobot_decowam.armdog.convert import ConvertConfig
from lerobot_decowam.armdog.synthetic import write_synthetic_episode
from lerobot_decowam.armdog.writer import VideoOptions

REPO_ROOT = Path(__file__).resolve().parents[2]

FAST_VIDEO = VideoOptions(vcodec="h264", preset="ultrafast")


@pytest.fixture
def raw_root(tmp_path: Path) -> Path:
    root = tmp_path / "raw"
    root.mkdir()
    return root


@pytest.fixture
def make_episode(raw_root: Path):
    """`make_episode("task/name.hdf5", **write_synthetic_episode kwargs) -> (path, Signals)`."""

    def make(source: str = "box_move/ep0.hdf5", **kwargs):
        path = raw_root / source
        kwargs.setdefault("seconds", 2.5)
        return path, write_synthetic_episode(path, **kwargs)

    return make


@pytest.fixture
def fast_config(tmp_path: Path, raw_root: Path):
    """`fast_config(**overrides) -> ConvertConfig` writing to tmp_path/out with h264 ultrafast video."""

    def make(**overrides) -> ConvertConfig:
        values = {
            "raw_root": raw_root,
            "output_root": tmp_path / "out",
            "repo_id": "local/armdog_test",
            "video": FAST_VIDEO,
            "text_encoder": "none",
        }
        values.update(overrides)
        return ConvertConfig(**values)

    return make
