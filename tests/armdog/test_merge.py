"""The merge writes every merged file once and gives the dataset LeRobot's own appends give."""

from __future__ import annotations

import contextlib
import json
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets import aggregate

from lerobot_decowam.armdog import merge
from lerobot_decowam.armdog.convert import ConvertConfig, convert
from lerobot_decowam.armdog.episode import EpisodeOptions, align_episode
from lerobot_decowam.armdog.schema import read_episode
from lerobot_decowam.armdog.synthetic import INDEX_BITS, decode_frame_index, write_synthetic_episode

from .conftest import FAST_VIDEO

EPISODES = 5
VIDEO = "observation.images.head"


@pytest.fixture(scope="module")
def shard(tmp_path_factory) -> tuple[Path, ConvertConfig]:
    """Five converted parts (one shard of one, not merged) and the config that made them."""
    tmp = tmp_path_factory.mktemp("merge")
    for i in range(EPISODES):
        write_synthetic_episode(tmp / "raw" / "box_move" / f"ep{i}.hdf5", seconds=2.5, seed=i)
    config = ConvertConfig(
        raw_root=tmp / "raw",
        output_root=tmp / "parts",
        repo_id="local/armdog_merge",
        video=FAST_VIDEO,
        text_encoder="none",
        keep_parts=True,
    )
    assert convert(replace(config, shard=(0, 1))).converted == EPISODES
    return tmp / "parts", config


def _merge(shard: tuple[Path, ConvertConfig], out: Path) -> Path:
    root, config = shard
    merge.merge_parts([root], replace(config, output_root=out))
    return out


def _small_files(monkeypatch, root: Path) -> None:
    """Limit merged data and video files to about two parts each, so the merge rotates files."""
    part_videos = [p.stat().st_size for p in (root / ".armdog" / "parts").glob("*/videos/**/*.mp4")]
    part_data = [
        aggregate.get_parquet_file_size_in_mb(p) for p in (root / ".armdog" / "parts").glob("*/data/**/*.parquet")
    ]
    monkeypatch.setattr(aggregate, "DEFAULT_VIDEO_FILE_SIZE_IN_MB", 2.5 * max(part_videos) / 2**20)
    monkeypatch.setattr(aggregate, "DEFAULT_DATA_FILE_SIZE_IN_MB", 2.5 * max(part_data))


def _structure(out: Path) -> dict:
    """Everything the merged dataset says about where its episodes are, and its frame tables."""
    episodes = pd.concat([pd.read_parquet(p) for p in sorted((out / "meta/episodes").rglob("*.parquet"))])
    columns = [c for c in episodes.columns if not c.startswith("stats/")]
    data = {
        p.relative_to(out).as_posix(): pd.read_parquet(p)[["index", "episode_index", "frame_index", "timestamp"]]
        for p in sorted((out / "data").rglob("*.parquet"))
    }
    return {
        "episodes": episodes[columns].to_dict("list"),
        "data": {k: v.to_dict("list") for k, v in data.items()},
        "videos": sorted(p.relative_to(out).as_posix() for p in (out / "videos").rglob("*.mp4")),
        "info": json.loads((out / "meta/info.json").read_text()),
    }


def test_each_merged_file_is_written_once(shard, tmp_path, monkeypatch):
    writes: list[Path] = []
    concatenations: list[int] = []
    concatenate = aggregate.concatenate_video_files
    one_group = aggregate.to_parquet_one_row_group_per_episode
    to_parquet = pd.DataFrame.to_parquet

    def counting_concatenate(paths, out, *args, **kwargs):
        writes.append(Path(out))
        concatenations.append(len(paths))
        return concatenate(paths, out, *args, **kwargs)

    def counting_one_group(df, path):
        writes.append(Path(path))
        return one_group(df, path)

    def counting_to_parquet(self, path, *args, **kwargs):
        writes.append(Path(path))
        return to_parquet(self, path, *args, **kwargs)

    monkeypatch.setattr(aggregate, "concatenate_video_files", counting_concatenate)
    monkeypatch.setattr(aggregate, "to_parquet_one_row_group_per_episode", counting_one_group)
    monkeypatch.setattr(pd.DataFrame, "to_parquet", counting_to_parquet)
    _merge(shard, tmp_path / "out")
    merged = [p for p in writes if "data" in p.parts or "videos" in p.parts or "episodes" in p.parts]
    assert merged and max(Counter(merged).values()) == 1
    assert concatenations == [EPISODES]  # one stream copy of all five videos, not four appends


def test_rotated_files_match_lerobot_appends_and_decode_the_chosen_frames(shard, tmp_path, monkeypatch):
    _small_files(monkeypatch, shard[0])
    ours = _structure(_merge(shard, tmp_path / "deferred"))
    with monkeypatch.context() as m:
        m.setattr(merge, "deferred_appends", contextlib.nullcontext)
        assert _structure(_merge(shard, tmp_path / "appended")) == ours
    assert len(ours["videos"]) == 3 and len(ours["data"]) == 3  # 2 + 2 + 1 parts per file

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/armdog_merge", root=tmp_path / "deferred", video_backend="pyav")
    assert ds.meta.total_episodes == EPISODES
    for e in range(EPISODES):
        ep = read_episode(shard[1].raw_root / "box_move" / f"ep{e}.hdf5")
        grid, arrays, idx, _ = align_episode(ep, EpisodeOptions(repo_id="x"))
        ep.close()
        start = int(ds.meta.episodes[e]["dataset_from_index"])
        for k in range(len(grid)):
            item = ds[start + k]
            assert decode_frame_index(item[VIDEO].numpy()) == idx["head"][k] % (1 << INDEX_BITS)
            np.testing.assert_array_equal(item["observation.state"].numpy(), arrays["observation.state"][k])


def test_a_merge_records_the_options_the_parts_were_converted_with(shard, tmp_path):
    """`--merge-shards SHARDS --output-root OUT --repo-id NAME`, as the conversion guide writes it, repeats no
    conversion option; `conversion.json`, published with the dataset, must still name the options its episodes
    were converted with (here h264 video), not the merge command's defaults."""
    root, config = shard
    bare = ConvertConfig(raw_root=None, output_root=tmp_path / "out", repo_id=config.repo_id, keep_parts=True)
    merge.merge_parts([root], replace(bare, text_encoder="none"))
    arguments = json.loads((tmp_path / "out/meta/armdog/conversion.json").read_text())["arguments"]
    info = json.loads((tmp_path / "out/meta/info.json").read_text())
    assert info["features"][VIDEO]["info"]["video.codec"] == config.video.vcodec == "h264"
    converted_with = json.loads(json.dumps(config.to_dict()))
    for option in ("fps", "image_size", "depth", "thresholds", "video"):
        assert arguments[option] == converted_with[option], option
