"""Pushing a converted dataset through LeRobot's `push_to_hub`, with the Hub replaced at its API boundary.

No network: `HfApi.create_repo`, `HfApi.upload_folder`, the card's `upload_file`, the tag calls
and the card's server-side `validate` are the only stand-ins. What the Hub would hold is
reloaded as a LeRobotDataset and its card is checked to be the datasheet.
"""

from __future__ import annotations

import fnmatch
import shutil
from pathlib import Path

import huggingface_hub.repocard
import pytest
import yaml
from huggingface_hub import DatasetCard, HfApi

from lerobot_decowam.armdog.convert import ConversionError, convert
from lerobot_decowam.armdog.hub import datasheet_description, push_dataset


def fake_hub(monkeypatch, remote: Path) -> list[str]:
    """Route LeRobot's push into `remote`; returns the list that collects the created tags."""
    tags: list[str] = []

    def upload_folder(self, *, folder_path, ignore_patterns, **_):
        for path in Path(folder_path).rglob("*"):
            name = path.relative_to(folder_path).as_posix()
            if path.is_file() and not any(fnmatch.fnmatch(name, p + "*") for p in ignore_patterns or []):
                (remote / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, remote / name)

    def upload_file(*, path_or_fileobj, path_in_repo, **_):
        shutil.copy2(path_or_fileobj, remote / path_in_repo)

    monkeypatch.setattr(HfApi, "create_repo", lambda self, **_: None)
    monkeypatch.setattr(HfApi, "upload_folder", upload_folder)
    monkeypatch.setattr(huggingface_hub.repocard, "upload_file", upload_file)
    monkeypatch.setattr(HfApi, "delete_tag", lambda self, *a, **_: None)
    monkeypatch.setattr(HfApi, "create_tag", lambda self, repo_id, *, tag, **_: tags.append(tag))
    monkeypatch.setattr(DatasetCard, "validate", lambda self, **_: None)
    return tags


def test_push_keeps_the_datasheet_and_license_as_the_hub_card(make_episode, fast_config, tmp_path, monkeypatch):
    make_episode("box_move/ep0.hdf5", seed=1)
    make_episode("box_val__a/ep0.hdf5", seed=2)
    config = fast_config(license="cc-by-nc-4.0")
    convert(config)
    remote = tmp_path / "remote"
    tags = fake_hub(monkeypatch, remote)
    push_dataset(config.output_root, config.repo_id)

    assert tags == ["v3.0"]
    for name in ("meta/info.json", "meta/armdog/integrity.jsonl", "meta/armdog/conversion.json"):
        assert (remote / name).is_file(), name
    card = (remote / "README.md").read_text()
    header = yaml.safe_load(card.split("---\n")[1])
    assert header["license"] == "cc-by-nc-4.0"
    assert {"LeRobot", "armdog", "mobile-manipulation"} <= set(header["tags"])
    for section in ("Motivation", "Composition", "Collection", "Preprocessing", "Uses", "Distribution", "Maintenance"):
        assert f"### {section}\n" in card, section
    assert "Episodes: 2; frames:" in card

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    pushed = LeRobotDataset(config.repo_id, root=remote, video_backend="pyav")
    assert pushed.num_episodes == 2 and len(pushed[0]["observation.state"]) == 14


def test_datasheet_description_drops_header_and_title_and_demotes_sections():
    readme = "---\nlicense: x\ntags:\n- a\n---\n# name\n\n**License:** `x`\n\n## Motivation\nwhy\n"
    assert datasheet_description(readme) == "**License:** `x`\n\n### Motivation\nwhy\n"


def test_push_refuses_a_folder_that_is_not_a_finished_conversion(tmp_path):
    with pytest.raises(ConversionError, match="not a finished conversion"):
        push_dataset(tmp_path, "you/armdog")


def test_cli_push_failure_is_one_line_and_keeps_the_dataset(make_episode, fast_config, capsys, monkeypatch):
    from lerobot_decowam.armdog.hub import main

    make_episode("box_move/ep0.hdf5", seed=1)
    config = fast_config()
    convert(config)
    before = sorted(p.relative_to(config.output_root) for p in config.output_root.rglob("*"))
    capsys.readouterr()
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", True)  # the Hub cannot be reached
    assert main(["--root", str(config.output_root), "--repo-id", "you/armdog"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: pushing {config.output_root} to the Hub as you/armdog failed")
    assert sorted(p.relative_to(config.output_root) for p in config.output_root.rglob("*")) == before
