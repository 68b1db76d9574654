"""A resumed conversion re-checks its finished parts against the raw files and equals a fresh one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from lerobot_decowam.armdog import convert as convert_module
from lerobot_decowam.armdog.convert import ConversionError, convert
from lerobot_decowam.armdog.scan import part_key
from lerobot_decowam.armdog.synthetic import write_synthetic_corpus
from lerobot_decowam.hashing import file_sha256

from .conftest import REPO_ROOT

SOURCES = [f"box_move/episode_{i:04d}.hdf5" for i in range(4)]
CHANGED = SOURCES[1]


class StoppedBeforeMerge(Exception):
    pass


def stop_before_merge(*args, **kwargs):
    raise StoppedBeforeMerge


def convert_without_merge(config, monkeypatch) -> None:
    """Convert every episode into its part, then stop as a killed run would: before the merge."""
    with monkeypatch.context() as patch:
        patch.setattr(convert_module, "merge_parts", stop_before_merge)
        with pytest.raises(StoppedBeforeMerge):
            convert(config)


def correct_arm_qpos(path: Path) -> None:
    """Change `arm/qpos` in place, as a user fixing a calibration offset would."""
    with h5py.File(path, "r+") as f:
        f["arm/qpos"][...] = f["arm/qpos"][()] + 0.25


def records(out: Path, name: str) -> list[dict]:
    return [json.loads(line) for line in (out / "meta" / "armdog" / name).read_text().splitlines()]


def frames(out: Path) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in sorted((out / "data").rglob("*.parquet"))], ignore_index=True)


def published(out: Path) -> dict[str, bytes]:
    """Every published file but `conversion.json` (it holds the run's time and resume log), by path."""
    skip = {Path("meta/armdog/conversion.json")}
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and ".armdog" not in p.parts and p.relative_to(out) not in skip
    }


@pytest.fixture
def corpus(raw_root: Path) -> Path:
    write_synthetic_corpus(raw_root, {"box_move": ("move the box", 4)}, seconds=2.5, camera_shape=(48, 64))
    return raw_root


def test_resume_converts_a_changed_source_again_and_matches_a_fresh_conversion(
    corpus, fast_config, monkeypatch, tmp_path
):
    convert_without_merge(fast_config(keep_parts=True), monkeypatch)
    parts = tmp_path / "out" / ".armdog" / "parts"
    before = {p.parent.name: p.stat().st_mtime_ns for p in parts.glob("*/armdog_record.json")}
    assert len(before) == 4
    old_arm = np.stack(frames(parts / part_key(CHANGED))["observation.state"])[:, :6]
    old_sha256 = file_sha256(corpus / CHANGED)
    correct_arm_qpos(corpus / CHANGED)
    new_sha256 = file_sha256(corpus / CHANGED)
    assert new_sha256 != old_sha256

    summary = convert(fast_config(resume=True, keep_parts=True))
    assert summary.converted == 4 and summary.reconverted == (CHANGED,) and summary.gone == ()
    after = {p.parent.name: p.stat().st_mtime_ns for p in parts.glob("*/armdog_record.json")}
    redone = {k for k in before if after[k] != before[k]}
    assert len(redone) == 1  # the three unchanged parts were kept as they were

    out = tmp_path / "out"
    integrity = {r["source"]: r for r in records(out, "integrity.jsonl")}
    assert integrity[CHANGED]["sha256"] == new_sha256
    conversion = json.loads((out / "meta/armdog/conversion.json").read_text())
    assert conversion["resume"] == {"reconverted": [CHANGED], "sources_gone": []}

    fresh = tmp_path / "fresh"
    convert(fast_config(output_root=fresh))
    assert records(out, "integrity.jsonl") == records(fresh, "integrity.jsonl")
    assert records(out, "quarantine.jsonl") == records(fresh, "quarantine.jsonl")
    pd.testing.assert_frame_equal(frames(out), frames(fresh))
    resumed_files, fresh_files = published(out), published(fresh)
    assert sorted(resumed_files) == sorted(fresh_files)
    assert [name for name in fresh_files if resumed_files[name] != fresh_files[name]] == []
    # The corrected joint angles are what the dataset holds (state channels 0-5 are the arm's, wrapped).
    episode = frames(out).query(f"episode_index == {integrity[CHANGED]['episode_index']}")
    new_arm = np.stack(episode["observation.state"])[:, :6]
    assert np.allclose(np.angle(np.exp(1j * (new_arm - old_arm))), 0.25, atol=1e-4)
    fresh_conversion = json.loads((fresh / "meta/armdog/conversion.json").read_text())
    assert fresh_conversion["resume"] == {"reconverted": [], "sources_gone": []}


def test_resume_leaves_out_a_source_whose_file_is_gone(corpus, fast_config, monkeypatch, tmp_path):
    convert_without_merge(fast_config(), monkeypatch)
    gone = SOURCES[2]
    (corpus / gone).unlink()
    summary = convert(fast_config(resume=True))
    assert summary.inputs == 3 and summary.converted == 3 and summary.gone == (gone,)
    out = tmp_path / "out"
    assert [r["source"] for r in records(out, "integrity.jsonl")] == [s for s in SOURCES if s != gone]
    assert json.loads((out / "meta/info.json").read_text())["total_episodes"] == 3
    conversion = json.loads((out / "meta/armdog/conversion.json").read_text())
    assert conversion["resume"] == {"reconverted": [], "sources_gone": [gone]}


def test_resume_converts_a_quarantined_source_again_once_it_is_fixed(corpus, fast_config, monkeypatch, tmp_path):
    broken = corpus / SOURCES[3]
    good_bytes = broken.read_bytes()
    broken.write_bytes(good_bytes[: len(good_bytes) // 3])  # a truncated copy, quarantined as unreadable
    convert_without_merge(fast_config(), monkeypatch)
    assert (tmp_path / "out" / ".armdog" / "quarantine").is_dir()
    broken.write_bytes(good_bytes)
    summary = convert(fast_config(resume=True))
    assert summary.converted == 4 and summary.quarantined == 0 and summary.reconverted == (SOURCES[3],)


def test_an_empty_raw_root_is_an_error_and_writes_nothing(raw_root, tmp_path, fast_config):
    (raw_root / "box_move").mkdir()
    (raw_root / "box_move" / "notes.txt").write_text("no episodes here")
    out = tmp_path / "out"
    with pytest.raises(ConversionError, match="holds no episode files"):
        convert(fast_config(output_root=out))
    assert not out.exists()
    script = REPO_ROOT / "converters" / "armdog_to_lerobot.py"
    result = subprocess.run(
        [sys.executable, str(script), "--raw-root", str(raw_root), "--output-root", str(out), "--repo-id", "local/x"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 2 and not out.exists()
    assert result.stderr.strip().splitlines() == [
        f"error: --raw-root {raw_root} holds no episode files; expected <task_folder>/<episode>.hdf5 (or .h5) below it."
    ]
