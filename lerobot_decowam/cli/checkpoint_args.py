"""The arguments of the commands that score checkpoints on a dataset's episodes.

`decowam-replay` and `decowam-start-commands` both take `--dataset-root`, `--repo-id`,
`--split` or `--episodes`, and one `--checkpoint NAME=PATH` per model.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def named_checkpoint(text: str) -> tuple[str, str]:
    """`NAME=PATH` (or a bare PATH, named by itself) -> (name, local path or Hub id)."""
    name, sep, path = text.partition("=")
    if not sep:
        name, path = text, text
    if not name or not path:
        raise argparse.ArgumentTypeError(f"--checkpoint {text!r} must be NAME=PATH or PATH.")
    return name, path


def episode_list(text: str) -> list[int]:
    """`0,3,5` or `0-79` (inclusive) or a mix -> episode indices."""
    episodes = []
    try:
        for part in filter(None, (p.strip() for p in text.split(","))):
            first, sep, last = part.partition("-")
            episodes.extend(range(int(first), int(last) + 1) if sep else [int(part)])
    except ValueError:
        raise argparse.ArgumentTypeError(f"--episodes {text!r} must be integers or ranges like 0-79.") from None
    return episodes


def add_checkpoints_on_episodes(parser: argparse.ArgumentParser, dataset_help: str) -> None:
    """Add the dataset, its episodes (a split or a list) and the repeatable `--checkpoint`."""
    parser.add_argument("--dataset-root", required=True, type=Path, help=dataset_help)
    parser.add_argument("--repo-id", required=True, help="the dataset's repo id")
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--split", help="a split of the converter's meta/armdog/splits.json, e.g. box_val")
    which.add_argument("--episodes", type=episode_list, help="episode indices, e.g. 0-79 or 0,4,8")
    parser.add_argument(
        "--checkpoint", action="append", required=True, type=named_checkpoint, help="NAME=PATH, repeatable"
    )


def checked_checkpoints(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, str]:
    """`--checkpoint` as {name: path}, in the order given; a usage error when two share a name."""
    checkpoints = dict(args.checkpoint)
    if len(checkpoints) != len(args.checkpoint):
        parser.error("each --checkpoint needs its own name")
    return checkpoints
