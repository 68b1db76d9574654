"""End to end: a corpus with every fault class converts, nothing is lost, and LeRobot reads the result."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from lerobot_decowam.armdog.convert import ConvertConfig, convert
from lerobot_decowam.armdog.episode import EpisodeOptions, align_episode
from lerobot_decowam.armdog.schema import read_episode
from lerobot_decowam.armdog.synthetic import (
    INDEX_BITS,
    Backwards,
    Dropout,
    NonFinite,
    decode_frame_index,
    truncate_file,
    write_synthetic_episode,
)
from lerobot_decowam.hashing import file_sha256

from .conftest import FAST_VIDEO

GOOD = [
    "box_move/ep0.hdf5",
    "box_move/ep1.hdf5",
    "box_val__stay_01/ep0.hdf5",
    "box_val__stay_02/ep0.hdf5",
    "faults/gap_short.hdf5",
]
EXPECTED_QUARANTINE = {
    "faults/backwards.hdf5": "non_monotonic",
    "faults/gap_long.hdf5": "dropout",
    "faults/nan_long.hdf5": "non_finite",
    "faults/no_gripper.hdf5": "missing_stream",
    "faults/schema_v2.hdf5": "schema",
    "faults/short.hdf5": "too_short",
    "faults/truncated.hdf5": "unreadable",
    "zz_copy/ep0.hdf5": "duplicate",
}
SPLITS = 'box_val: ["box_val__*"]\ntrain: ["box_move", "faults"]\n'


def write_corpus(root: Path) -> None:
    instructions = {
        "box_move": "move the box",
        "box_val__stay_01": "stay by the box",
        "box_val__stay_02": "stay by the box",
        "faults": "pick the bottle",
    }
    for i, source in enumerate(GOOD):
        kwargs = {"faults": [Dropout("arm", 1.0, 0.1)]} if "gap_short" in source else {}
        write_synthetic_episode(
            root / source, seconds=2.5, seed=i, instruction=instructions[source.split("/")[0]], **kwargs
        )
    bad = {
        "backwards": {"faults": [Backwards("arm", 1.0)]},
        "gap_long": {"faults": [Dropout("command", 1.0, 0.6)]},
        "nan_long": {"faults": [NonFinite("arm", 1.0, 0.5)]},
        "no_gripper": {"omit": ("gripper",)},
        "schema_v2": {"schema_version": 2},
        "short": {"seconds": 0.6},
        "truncated": {},
    }
    for i, (name, kwargs) in enumerate(bad.items()):
        kwargs.setdefault("seconds", 2.5)
        write_synthetic_episode(root / f"faults/{name}.hdf5", seed=100 + i, **kwargs)
    truncate_file(root / "faults/truncated.hdf5", 0.5)
    (root / "zz_copy").mkdir()
    shutil.copy(root / "box_move/ep0.hdf5", root / "zz_copy/ep0.hdf5")


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("corpus") / "raw"
    write_corpus(root)
    (root.parent / "splits.yaml").write_text(SPLITS)
    return root


def config(corpus: Path, out: Path, **kw) -> ConvertConfig:
    kw.setdefault("text_encoder", "none")
    return ConvertConfig(
        raw_root=corpus,
        output_root=out,
        repo_id="local/armdog_test",
        video=FAST_VIDEO,
        splits=corpus.parent / "splits.yaml",
        **kw,
    )


@pytest.fixture(scope="module")
def converted(corpus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("converted") / "out"
    summary = convert(config(corpus, out, text_encoder="tiny"))
    assert summary.converted == len(GOOD) and summary.quarantined == len(EXPECTED_QUARANTINE)
    return out


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_nothing_is_lost(corpus, converted):
    integrity = read_jsonl(converted / "meta/armdog/integrity.jsonl")
    quarantine = read_jsonl(converted / "meta/armdog/quarantine.jsonl")
    inputs = sorted(p.relative_to(corpus).as_posix() for p in corpus.rglob("*.hdf5"))
    logged = [r["source"] for r in integrity] + [q["source"] for q in quarantine]
    assert sorted(logged) == inputs  # every input exactly once
    assert [r["source"] for r in integrity] == sorted(GOOD)
    assert [r["episode_index"] for r in integrity] == list(range(len(GOOD)))
    counts = json.loads((converted / "meta/armdog/conversion.json").read_text())["counts"]
    assert counts["inputs"] == len(inputs) and counts["converted"] + counts["quarantined"] == len(inputs)


def test_published_metadata_names_no_local_path(corpus, converted):
    """`meta/` and the card go to the Hub with the dataset: no directory of the converting machine in them."""
    machine = str(corpus.parents[1])
    for path in [converted / "README.md", *(converted / "meta").rglob("*")]:
        if path.suffix in {".json", ".jsonl", ".md"}:
            assert machine not in path.read_text(), path
    arguments = json.loads((converted / "meta/armdog/conversion.json").read_text())["arguments"]
    assert arguments["raw_root"] == corpus.name and "output_root" not in arguments
    assert arguments["splits"] == {"file": "splits.yaml", "sha256": file_sha256(corpus.parent / "splits.yaml")}


def test_every_fault_class_is_quarantined_with_its_reason(converted):
    quarantine = {q["source"]: q for q in read_jsonl(converted / "meta/armdog/quarantine.jsonl")}
    assert {s: q["reason"] for s, q in quarantine.items()} == EXPECTED_QUARANTINE
    assert all(q["detail"] for q in quarantine.values())
    dup = quarantine["zz_copy/ep0.hdf5"]
    assert dup["duplicate_of"] == "box_move/ep0.hdf5" and dup["duplicate_of_episode_index"] == 0


def test_integrity_records(corpus, converted):
    records = {r["source"]: r for r in read_jsonl(converted / "meta/armdog/integrity.jsonl")}
    import hashlib

    rec = records["faults/gap_short.hdf5"]
    assert rec["sha256"] == hashlib.sha256((corpus / "faults/gap_short.hdf5").read_bytes()).hexdigest()
    assert rec["streams"]["arm"]["frames_repaired"] == 2 and rec["streams"]["arm"]["repairs"][0]["kind"] == "gap"
    for r in records.values():
        assert set(r["streams"]) == {"arm", "gripper", "base", "command", "camera/head"}
        for s in r["streams"].values():
            assert {"rate_hz", "samples_dropped", "frames_repaired", "max_alignment_error_s"} <= set(s)
        assert 0 <= r["max_camera_staleness_s"]["head"] < 1 / 30 + 1e-9


def test_lerobot_dataset_loads_with_the_chosen_frames(corpus, converted):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/armdog_test", root=converted, video_backend="pyav")
    assert ds.meta.total_episodes == len(GOOD) and ds.fps == 15
    assert ds.meta.features["observation.state"]["names"][7:10] == ["base_vx", "base_vy", "base_wz"]
    ep = read_episode(corpus / "box_move/ep1.hdf5")
    grid, arrays, idx, _ = align_episode(ep, EpisodeOptions(repo_id="x"))
    ep.close()
    start = int(ds.meta.episodes[1]["dataset_from_index"])
    for k in range(len(grid)):
        item = ds[start + k]
        assert item["task"] == "move the box"
        assert decode_frame_index(item["observation.images.head"].numpy()) == idx["head"][k] % (1 << INDEX_BITS)
        np.testing.assert_array_equal(item["observation.state"].numpy(), arrays["observation.state"][k])
        np.testing.assert_array_equal(item["action"].numpy(), arrays["action"][k])
    loader = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True, num_workers=0)
    batch = next(iter(loader))
    assert batch["observation.images.head"].shape == (8, 3, 32, 40) and batch["action"].shape == (8, 14)


def test_splits_manifest_and_card(converted):
    splits = json.loads((converted / "meta/armdog/splits.json").read_text())
    assert splits["splits"]["box_val"]["episode_indices"] == [2, 3]
    assert splits["splits"]["train"]["episode_indices"] == [0, 1, 4]
    assert splits["unassigned_episode_indices"] == []
    card = (converted / "README.md").read_text()
    for section in ("Motivation", "Composition", "Collection", "Preprocessing", "Uses", "Distribution", "Maintenance"):
        assert f"## {section}" in card
    assert "license: cc-by-4.0" in card and "Episodes: 5; frames: 190" in card and "duplicate: 1" in card


def test_second_conversion_with_two_workers_reproduces_the_manifest(corpus, converted, tmp_path):
    summary = convert(config(corpus, tmp_path / "again", workers=2))
    assert summary.converted == len(GOOD)
    a = json.loads((converted / "meta/armdog/splits.json").read_text())
    b = json.loads((tmp_path / "again/meta/armdog/splits.json").read_text())
    assert a["manifest_hash"] == b["manifest_hash"] and a == b
    assert read_jsonl(converted / "meta/armdog/integrity.jsonl") == read_jsonl(
        tmp_path / "again/meta/armdog/integrity.jsonl"
    )


def test_shards_merge_into_the_same_dataset(corpus, converted, tmp_path):
    from lerobot_decowam.armdog.merge import merge_parts

    for i in range(2):
        s = convert(config(corpus, tmp_path / f"shard{i}", shard=(i, 2)))
        assert not s.merged and not (tmp_path / f"shard{i}/meta").exists()
    summary = merge_parts([tmp_path / "shard0", tmp_path / "shard1"], config(corpus, tmp_path / "merged"))
    assert summary.converted == len(GOOD) and summary.quarantined == len(EXPECTED_QUARANTINE)
    assert read_jsonl(tmp_path / "merged/meta/armdog/integrity.jsonl") == read_jsonl(
        converted / "meta/armdog/integrity.jsonl"
    )
    a = json.loads((converted / "meta/armdog/splits.json").read_text())["manifest_hash"]
    b = json.loads((tmp_path / "merged/meta/armdog/splits.json").read_text())["manifest_hash"]
    assert a == b


def test_task_embeddings_are_written_once_per_task(converted):
    conversion = json.loads((converted / "meta/armdog/conversion.json").read_text())
    emb = conversion["text_embeddings"]
    assert emb["preset"] == "tiny" and emb["dim"] > 0 and emb["num_tasks"] == 3 and emb["encoder"]
    for name in emb["files"]:
        assert (converted / name).is_file()


def test_lerobot_train_consumes_the_output(converted, tmp_path):
    """A two-step ACT run on one split, read with the pyav backend, entirely offline."""
    cmd = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        "--dataset.repo_id=local/armdog_test",
        f"--dataset.root={converted}",
        "--dataset.video_backend=pyav",
        "--dataset.episodes=[2,3]",
        "--policy.type=act",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.pretrained_backbone_weights=null",
        "--policy.dim_model=32",
        "--policy.n_heads=2",
        "--policy.dim_feedforward=64",
        "--policy.n_encoder_layers=1",
        "--policy.n_decoder_layers=1",
        "--policy.chunk_size=4",
        "--policy.n_action_steps=4",
        "--policy.use_vae=false",
        "--batch_size=2",
        "--num_workers=0",
        "--steps=2",
        "--save_checkpoint=false",
        "--wandb.enable=false",
        f"--output_dir={tmp_path / 'train'}",
    ]
    res = subprocess.run(
        cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600, env={**os.environ, "HF_HUB_OFFLINE": "1"}
    )
    assert res.returncode == 0, res.stderr[-3000:]
    assert "dataset.num_episodes=2" in res.stdout + res.stderr and "End of training" in res.stdout + res.stderr


# What lerobot-doctor 0.2.0 reports on a correct ARMDOG output (documented in docs/armdog_conversion.md):
# padding channels 10-13 are constant zero, and these test episodes are shorter than ACT's default chunk.
EXPECTED_DOCTOR_WARNINGS = [
    r"(observation\.state|action)\[1[0-3]\]: zero variance \(constant value 0\.0000\)",
    r"stats\.json\[(observation\.state|action)\]: 4 dimension\(s\) have zero std",
    r"(observation\.state|action): 4 constant dimension\(s\) across ALL episodes: dim 10 .*dim 13",
    r"\d+/\d+ episodes shorter than chunk_size=50",
]


def test_lerobot_doctor_finds_only_the_expected_warnings(converted):
    doctor = Path(sys.executable).with_name("lerobot-doctor")
    res = subprocess.run([str(doctor), "check", str(converted), "--json"], capture_output=True, text=True, timeout=300)
    report = json.loads(res.stdout)
    assert report["summary"]["FAIL"] == 0 and report["total_episodes"] == len(GOOD)
    warnings = [m["message"] for c in report["checks"] for m in c["messages"] if m["severity"] == "WARN"]
    unexpected = [w for w in warnings if not any(re.search(p, w) for p in EXPECTED_DOCTOR_WARNINGS)]
    assert warnings and unexpected == []
