"""Split manifests: the hash follows exactly what defines a split, and a bad splits file is one clear sentence."""

from __future__ import annotations

import copy
import json

import pytest

from lerobot_decowam.armdog.convert import ConversionError, convert
from lerobot_decowam.armdog.splits import compute_splits, load_split_spec
from lerobot_decowam.armdog.synthetic import write_synthetic_episode

from ..scripts import load_script
from .conftest import REPO_ROOT

SPEC = {"train": ["box_move", "bottle_*"], "val": ["box_val__*"]}


def record(index: int, folder: str, name: str, sha: str, frames: int = 30) -> dict:
    """An integrity record with the fields a split is built from, and others it must not depend on."""
    return {
        "episode_index": index,
        "source": f"{folder}/{name}.hdf5",
        "sha256": sha * 64,
        "task_folder": folder,
        "frames": frames,
        "duration_s": frames / 15,
        "instruction": "move the box",
    }


RECORDS = [
    record(0, "bottle_lift", "ep0", "a"),
    record(1, "box_move", "ep0", "b"),
    record(2, "box_move", "ep1", "c"),
    record(3, "box_val__left", "ep0", "d"),
    record(4, "box_val__right", "ep0", "e"),
]


def hashes(records: list[dict], spec: dict[str, list[str]] = SPEC) -> tuple[str, dict[str, str]]:
    """(manifest hash, {split: hash})."""
    splits = compute_splits(records, spec)
    return splits["manifest_hash"], {name: s["hash"] for name, s in splits["splits"].items()}


def test_identical_inputs_give_identical_manifests_in_any_order():
    splits = compute_splits(RECORDS, SPEC)
    assert splits["splits"]["train"]["episode_indices"] == [0, 1, 2]
    assert splits["splits"]["val"]["episode_indices"] == [3, 4]
    assert splits["splits"]["train"]["frames"] == 90 and splits["unassigned_episode_indices"] == []
    assert compute_splits(copy.deepcopy(RECORDS), dict(SPEC)) == splits
    assert compute_splits(RECORDS[::-1], dict(reversed(SPEC.items()))) == splits  # record and split order
    other = [{**r, "duration_s": 99.0, "instruction": "other words"} for r in RECORDS]
    assert hashes(other) == hashes(RECORDS)  # fields outside (index, source, sha256) do not count


@pytest.mark.parametrize(
    "change, changed_split",
    [
        (lambda rs: rs[:-1], "val"),  # an episode fewer
        (lambda rs: [*rs, record(5, "bottle_pour", "ep0", "f")], "train"),  # an episode more
        (lambda rs: [{**r, "sha256": "0" * 64} if r["episode_index"] == 1 else r for r in rs], "train"),  # new bytes
        (lambda rs: [{**r, "source": "box_move/renamed.hdf5"} if r["episode_index"] == 2 else r for r in rs], "train"),
        # the same episodes under other indices (a source added before them in sorted order)
        (
            lambda rs: [{**r, "episode_index": r["episode_index"] + 1} if r["episode_index"] >= 3 else r for r in rs],
            "val",
        ),
    ],
    ids=["episode_removed", "episode_added", "sha256_changed", "source_renamed", "indices_shifted"],
)
def test_a_changed_episode_set_changes_its_split_hash_and_the_manifest(change, changed_split):
    manifest, per_split = hashes(RECORDS)
    new_manifest, new_per_split = hashes(change(copy.deepcopy(RECORDS)))
    assert new_manifest != manifest
    assert new_per_split[changed_split] != per_split[changed_split]
    untouched = next(name for name in SPEC if name != changed_split)
    assert new_per_split[untouched] == per_split[untouched]


@pytest.mark.parametrize(
    "spec",
    [
        {"train": ["box_move", "bottle_*"], "val": ["box_val__left"]},  # one episode fewer in val
        {"train": ["box_move", "bottle_*"], "held_out": ["box_val__*"]},  # a split renamed
        {"train": ["box_move", "bottle_*"]},  # a split dropped
        {"train": ["box_move", "bottle_*"], "val": ["box_val__*"], "bottle": ["bottle_*"]},  # a split added
    ],
    ids=["glob_narrowed", "split_renamed", "split_dropped", "split_added"],
)
def test_a_changed_split_spec_changes_the_manifest(spec):
    assert hashes(RECORDS, spec)[0] != hashes(RECORDS)[0]


def test_the_converter_manifest_follows_the_raw_bytes(raw_root, fast_config, tmp_path):
    """Converting again after one raw file was re-recorded changes its split's hash and no other."""
    spec = tmp_path / "splits.yaml"
    spec.write_text('train: ["box_move"]\nval: ["box_val__*"]\n')
    write_synthetic_episode(raw_root / "box_move/ep0.hdf5", seconds=2.0, seed=1)
    write_synthetic_episode(raw_root / "box_val__a/ep0.hdf5", seconds=2.0, seed=2)
    convert(fast_config(splits=spec, output_root=tmp_path / "first"))
    write_synthetic_episode(raw_root / "box_move/ep0.hdf5", seconds=2.0, seed=3)
    convert(fast_config(splits=spec, output_root=tmp_path / "second"))
    first, second = (json.loads((tmp_path / o / "meta/armdog/splits.json").read_text()) for o in ("first", "second"))
    assert first["manifest_hash"] != second["manifest_hash"]
    assert first["splits"]["train"]["hash"] != second["splits"]["train"]["hash"]
    assert first["splits"]["val"] == second["splits"]["val"]
    (before,), (after,) = first["splits"]["train"]["episodes"], second["splits"]["train"]["episodes"]
    integrity = json.loads((tmp_path / "second/meta/armdog/integrity.jsonl").read_text().splitlines()[0])
    assert after["sha256"] == integrity["sha256"] != before["sha256"]


# A bad splits file: (content, text the error must contain, with {path} the file's path).
NOT_A_LIST = "split {split!r} in {path} must map to a non-empty list of glob strings, got {got}."
MALFORMED = {
    "bad_yaml": ("train: [box_move\nval: x\n", "--splits {path} cannot be read as YAML"),
    "empty_file": ("", "--splits {path} must be a non-empty mapping of split name to a list of globs."),
    "a_list": ("- box_move\n- box_val__*\n", "--splits {path} must be a non-empty mapping"),
    "a_string_not_a_list": ("train: box_move\n", NOT_A_LIST.format(split="train", path="{path}", got="'box_move'")),
    "an_empty_list": ("train: []\n", NOT_A_LIST.format(split="train", path="{path}", got="[]")),
    "no_globs": ("train:\n", NOT_A_LIST.format(split="train", path="{path}", got="None")),
    "numbers_as_globs": ("train: [1, 2]\n", NOT_A_LIST.format(split="train", path="{path}", got="[1, 2]")),
    "an_unknown_nesting_key": (
        "splits:\n  train: [box_move]\n",
        NOT_A_LIST.format(split="splits", path="{path}", got="{{'train': ['box_move']}}"),
    ),
}


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_malformed_splits_file_is_one_sentence_naming_the_problem(name, tmp_path, raw_root, fast_config):
    content, expected = MALFORMED[name]
    path = tmp_path / "splits.yaml"
    path.write_text(content)
    with pytest.raises(ValueError) as info:
        load_split_spec(path)
    message = str(info.value)
    assert expected.format(path=path) in message
    assert "\n" not in message and message.endswith((".", ").")), message
    # The converter refuses it before it writes anything.
    write_synthetic_episode(raw_root / "box_move/ep0.hdf5", seconds=2.0)
    with pytest.raises(ConversionError) as refused:
        convert(fast_config(splits=path))
    assert str(refused.value) == message and not (tmp_path / "out").exists()


def test_a_split_name_that_is_not_a_string_is_named_as_the_problem(tmp_path):
    path = tmp_path / "splits.yaml"
    path.write_text("1: [box_move]\n")
    with pytest.raises(ValueError) as info:
        load_split_spec(path)
    # The globs are fine; the message must say that the split's name is what is wrong.
    assert "name" in str(info.value).replace(str(path), "FILE"), info.value


def test_a_split_given_twice_is_refused_not_silently_replaced(tmp_path):
    path = tmp_path / "splits.yaml"
    path.write_text('train: ["box_move"]\nval: ["box_val__*"]\ntrain: ["bottle_*"]\n')
    with pytest.raises(ValueError) as info:
        load_split_spec(path)
    message = str(info.value).replace(str(path), "FILE")
    assert "train" in message and "\n" not in message, message


def test_a_split_that_names_no_task_folder_is_refused(raw_root, fast_config, tmp_path):
    """A mistyped glob would otherwise publish an empty split that training and replay silently use."""
    path = tmp_path / "splits.yaml"
    path.write_text('train: ["box_move"]\nval: ["box_vall__*"]\n')
    write_synthetic_episode(raw_root / "box_move/ep0.hdf5", seconds=2.0)
    write_synthetic_episode(raw_root / "box_val__a/ep0.hdf5", seconds=2.0, seed=1)
    with pytest.raises(ConversionError) as info:
        convert(fast_config(splits=path))
    message = str(info.value).replace(str(path), "FILE")
    assert "'val'" in message and "box_vall__*" in message and "\n" not in message, message


def test_the_converter_cli_reports_a_bad_splits_file_in_one_line(raw_root, tmp_path, capsys):
    """The converter script's `main` (run in this process; `test_cli` runs the script itself)."""
    cli = load_script(REPO_ROOT / "converters/armdog_to_lerobot.py", "armdog_to_lerobot")
    write_synthetic_episode(raw_root / "box_move/ep0.hdf5", seconds=2.0)
    path = tmp_path / "splits.yaml"
    path.write_text("train: box_move\n")
    capsys.readouterr()
    args = ["--raw-root", str(raw_root), "--output-root", str(tmp_path / "out"), "--repo-id", "local/x"]
    assert cli.main([*args, "--splits", str(path)]) == 2
    expected = f"split 'train' in {path} must map to a non-empty list of glob strings, got 'box_move'."
    assert capsys.readouterr().err.strip().splitlines() == [f"error: {expected}"]
    assert not (tmp_path / "out").exists()
