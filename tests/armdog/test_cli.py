"""The command line: exit codes, resume after a real interruption, and consumers of the output."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lerobot_decowam.armdog.convert import ConversionError, convert
from lerobot_decowam.armdog.synthetic import write_synthetic_corpus, write_synthetic_episode

from .conftest import REPO_ROOT

SCRIPT = REPO_ROOT / "converters" / "armdog_to_lerobot.py"
FAST = ["--vcodec", "h264", "--preset", "ultrafast", "--text-encoder", "none"]


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def test_exit_codes(raw_root, tmp_path):
    write_synthetic_episode(raw_root / "t/bad.hdf5", schema_version=3)
    res = run_cli(
        "--raw-root", str(raw_root), "--output-root", str(tmp_path / "o1"), "--repo-id", "local/x", *FAST, cwd=tmp_path
    )
    assert res.returncode == 1, res.stderr  # nothing could be converted
    assert "quarantined t/bad.hdf5: schema: root attribute schema_version is 3; expected 1." in res.stderr + res.stdout
    assert json.loads((tmp_path / "o1/meta/armdog/quarantine.jsonl").read_text())["reason"] == "schema"
    res = run_cli(
        "--raw-root",
        str(raw_root),
        "--output-root",
        str(tmp_path / "o2"),
        "--repo-id",
        "local/x",
        "--image-size",
        "32by40",
        cwd=tmp_path,
    )
    assert res.returncode == 2 and "--image-size must be HxW" in res.stderr
    res = run_cli(
        "--raw-root", str(raw_root), "--output-root", str(tmp_path / "o1"), "--repo-id", "local/x", *FAST, cwd=tmp_path
    )
    assert res.returncode == 2 and "is not empty; pass --resume" in res.stderr
    write_synthetic_episode(raw_root / "t/good.hdf5", seconds=2.0)
    res = run_cli(
        "--raw-root",
        str(raw_root),
        "--output-root",
        str(tmp_path / "o3"),
        "--repo-id",
        "local/x",
        *FAST,
        "--image-size",
        "24x40",
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    info = json.loads((tmp_path / "o3/meta/info.json").read_text())
    assert info["features"]["observation.images.head"]["shape"] == [24, 40, 3]


def test_resume_after_interruption(raw_root, tmp_path, fast_config):
    write_synthetic_corpus(raw_root, {"box_move": ("move the box", 6)}, seconds=4.0, camera_shape=(48, 64))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(SCRIPT),
            "--raw-root",
            str(raw_root),
            "--output-root",
            str(out),
            "--repo-id",
            "local/armdog_test",
            *FAST,
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    parts = out / ".armdog" / "parts"
    deadline = time.time() + 240
    while time.time() < deadline and len(list(parts.glob("*/armdog_record.json"))) < 2:
        time.sleep(0.02)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = {p.parent.name: p.stat().st_mtime_ns for p in parts.glob("*/armdog_record.json")}
    assert 2 <= len(done_before) < 6 and not (out / "meta/info.json").exists()  # it really was interrupted

    summary = convert(fast_config(resume=True, keep_parts=True))
    assert summary.converted == 6 and summary.quarantined == 0
    after = {p.parent.name: p.stat().st_mtime_ns for p in parts.glob("*/armdog_record.json")}
    assert all(after[k] == v for k, v in done_before.items())  # finished episodes were not redone
    integrity = [json.loads(x) for x in (out / "meta/armdog/integrity.jsonl").read_text().splitlines()]
    assert [r["source"] for r in integrity] == [f"box_move/episode_{i:04d}.hdf5" for i in range(6)]
    info = json.loads((out / "meta/info.json").read_text())
    assert info["total_episodes"] == 6 and info["total_frames"] == sum(r["frames"] for r in integrity)


def test_resume_refuses_other_options_and_finished_output(raw_root, fast_config):
    write_synthetic_episode(raw_root / "t/a.hdf5", seconds=2.0)
    convert(fast_config(keep_parts=True))
    with pytest.raises(ConversionError, match="options differ from the interrupted run"):
        convert(fast_config(resume=True, fps=10))
    assert convert(fast_config(resume=True)).converted == 1  # same options: nothing redone, merged again
    with pytest.raises(ConversionError, match="finished conversion; there is nothing to resume"):
        convert(fast_config(resume=True))
