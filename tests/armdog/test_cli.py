"""The command line: exit codes, resume after a real interruption, shards, the Hub, and consumers of the output."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from lerobot_decowam.armdog.convert import ConversionError, convert
from lerobot_decowam.armdog.synthetic import write_synthetic_corpus, write_synthetic_episode

from ..scripts import load_script
from .conftest import REPO_ROOT

SCRIPT = REPO_ROOT / "converters" / "armdog_to_lerobot.py"
FAST = ["--vcodec", "h264", "--preset", "ultrafast", "--text-encoder", "none"]


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The converter as a user runs it, with the Hub unreachable."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    return subprocess.run(
        [sys.executable, str(SCRIPT), *args], cwd=cwd, capture_output=True, text=True, timeout=300, env=env
    )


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


def test_shard_arguments_are_checked_before_any_work(raw_root, tmp_path):
    out = str(tmp_path / "o")
    res = run_cli(
        "--raw-root", str(raw_root), "--output-root", out, "--repo-id", "local/x", "--shard", "2/2", cwd=tmp_path
    )
    assert res.returncode == 2 and "--shard must be i/n with 0 <= i < n, got '2/2'" in res.stderr
    res = run_cli(
        "--raw-root", str(raw_root), "--output-root", out, "--repo-id", "local/x", "--shard", "0/2", "--push-to-hub",
        cwd=tmp_path,
    )  # fmt: skip
    assert res.returncode == 2 and "--push-to-hub needs a merged dataset; push after --merge-shards" in res.stderr
    res = run_cli("--output-root", out, "--repo-id", "local/x", cwd=tmp_path)
    assert res.returncode == 2 and "--raw-root is required unless --merge-shards is given" in res.stderr
    assert not (tmp_path / "o").exists()


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def frame_table(root: Path) -> pd.DataFrame:
    return pd.concat([pd.read_parquet(p) for p in sorted((root / "data").rglob("*.parquet"))], ignore_index=True)


@pytest.fixture
def cli(capsys, monkeypatch):
    """`cli(*args) -> (exit code, stdout, stderr)`: the converter script's `main`, in this process (no start-up
    cost), with the Hub unreachable."""
    import huggingface_hub.constants

    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)
    module = load_script(SCRIPT, "armdog_to_lerobot")

    def run(*args: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = module.main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    return run


def test_shards_merged_by_the_cli_equal_one_run_and_a_failed_push_keeps_them(raw_root, tmp_path, fast_config, cli):
    """`--shard 0/2` and `--shard 1/2`, then `--merge-shards ... --push-to-hub` with the Hub unreachable."""
    for i, source in enumerate(["box_move/ep0", "box_move/ep1", "box_move/ep2", "box_val__a/ep0"]):
        write_synthetic_episode(raw_root / f"{source}.hdf5", seconds=2.0, seed=i)
    write_synthetic_episode(raw_root / "faults/short.hdf5", seconds=0.6, seed=9)  # too short: quarantined
    (raw_root / "zz_copy").mkdir()
    shutil.copy(raw_root / "box_move/ep0.hdf5", raw_root / "zz_copy/ep0.hdf5")  # a duplicate in the other shard
    splits = tmp_path / "splits.yaml"
    splits.write_text('train: ["box_move"]\nval: ["box_val__*"]\n')
    options = ["--repo-id", "local/armdog_test", *FAST, "--splits", str(splits)]
    single = fast_config(splits=splits, output_root=tmp_path / "single")
    assert convert(single).converted == 4

    shard_sources = []
    for i in range(2):
        shard = tmp_path / f"shard{i}"
        code, out, err = cli("--raw-root", str(raw_root), "--output-root", str(shard), *options, "--shard", f"{i}/2")
        assert code == 0, err
        assert f"episodes converted as a shard in {shard}" in out
        assert not (shard / "meta").exists()  # a shard is not a dataset until merged
        (inputs,) = (shard / ".armdog" / "inputs").glob("*.json")
        shard_sources.append(json.loads(inputs.read_text()))
    everything = sorted(p.relative_to(raw_root).as_posix() for p in raw_root.rglob("*.hdf5"))
    assert all(shard_sources) and sorted(shard_sources[0] + shard_sources[1]) == everything  # each input once

    merged = tmp_path / "merged"
    shards = [str(tmp_path / "shard0"), str(tmp_path / "shard1")]
    code, out, err = cli("--merge-shards", *shards, "--output-root", str(merged), *options, "--push-to-hub")
    assert code == 1, err  # merged, but not pushed
    assert f"4 of 6 episodes merged into {merged}" in out
    (error,) = [line for line in err.splitlines() if "error" in line.lower()]
    assert error.startswith(f"error: pushing {merged} to the Hub as local/armdog_test failed (") and error.endswith(
        f"retry with python -m lerobot_decowam.armdog.hub --root {merged} --repo-id local/armdog_test"
    ), err

    # The merged dataset is the single run's: the same episodes, records, quarantine, splits and frames.
    for name in ("integrity.jsonl", "quarantine.jsonl"):
        assert read_jsonl(merged / "meta/armdog" / name) == read_jsonl(single.output_root / "meta/armdog" / name), name
    assert [q["reason"] for q in read_jsonl(merged / "meta/armdog/quarantine.jsonl")] == ["too_short", "duplicate"]
    for name in ("meta/armdog/splits.json", "meta/info.json", "meta/stats.json"):
        assert json.loads((merged / name).read_text()) == json.loads((single.output_root / name).read_text()), name
    pd.testing.assert_frame_equal(frame_table(merged), frame_table(single.output_root))

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/armdog_test", root=merged, video_backend="pyav")
    assert dataset.num_episodes == 4 and dataset[len(dataset) - 1]["observation.images.head"].shape[0] == 3
    assert not (tmp_path / "shard0" / ".armdog").exists() and not (tmp_path / "shard1" / ".armdog").exists()
    # Like a single run's output, the merged one is finished: there is nothing to resume.
    finished = "holds a finished conversion; there is nothing to resume"
    with pytest.raises(ConversionError, match=finished):
        convert(fast_config(splits=splits, output_root=single.output_root, resume=True))
    with pytest.raises(ConversionError, match=finished):
        convert(fast_config(splits=splits, output_root=merged, resume=True))
