"""Upload a converted dataset with LeRobot's `push_to_hub`, keeping its datasheet as the Hub's dataset card.

    python -m lerobot_decowam.armdog.hub --root OUT --repo-id NAME [--private]

pushes (again) a finished conversion; the converter's `--push-to-hub` calls the same function.
LeRobot's push uploads the dataset folder, then replaces `README.md` with a card generated
from its own template (license `apache-2.0` unless told otherwise). The datasheet and the
license the conversion recorded therefore go in as that card's license, tags and
description, so what the Hub shows is the datasheet under LeRobot's card header.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .convert import ConversionError

CARD_TAGS = ["armdog", "mobile-manipulation"]


def datasheet_description(readme: str) -> str:
    """The datasheet's sections without its YAML header and title, one heading level down."""
    body = readme
    if body.startswith("---\n"):
        end = body.find("\n---\n", 4)
        body = body[end + len("\n---\n") :] if end >= 0 else body
    lines = [line for line in body.strip().splitlines() if not line.startswith("# ")]
    return "\n".join("#" + line if line.startswith("## ") else line for line in lines).strip() + "\n"


def push_dataset(root: Path, repo_id: str, private: bool | None = None) -> None:
    """Push the finished conversion at `root` to the Hub as `repo_id` (network access required)."""
    conversion_path = root / "meta" / "armdog" / "conversion.json"
    readme = root / "README.md"
    if not conversion_path.exists() or not readme.exists():
        raise ConversionError(f"{root} is not a finished conversion (no meta/armdog/conversion.json or README.md).")
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    license_id = json.loads(conversion_path.read_text())["arguments"]["license"]
    LeRobotDataset(repo_id, root=root).push_to_hub(
        tags=CARD_TAGS,
        license=license_id,
        private=private,
        dataset_description=datasheet_description(readme.read_text()),
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Push a finished ARMDOG conversion to the Hugging Face Hub.")
    parser.add_argument("--root", type=Path, required=True, help="the converter's --output-root")
    parser.add_argument("--repo-id", required=True, help="Hub dataset id, e.g. you/armdog")
    parser.add_argument("--private", action="store_true", help="create the repository as private")
    args = parser.parse_args(argv)
    return push_or_report(args.root, args.repo_id, args.private or None)


def push_or_report(root: Path, repo_id: str, private: bool | None = None) -> int:
    """`push_dataset`, with any failure reported in one line and exit code 1; the local dataset is untouched."""
    try:
        push_dataset(root, repo_id, private)
    except Exception as exc:  # network, authentication and Hub errors surface as many types
        print(
            f"error: pushing {root} to the Hub as {repo_id} failed ({type(exc).__name__}: {exc}); the local "
            f"dataset is complete, retry with python -m lerobot_decowam.armdog.hub --root {root} --repo-id {repo_id}",
            file=sys.stderr,
        )
        return 1
    print(f"pushed {root} to https://huggingface.co/datasets/{repo_id}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
