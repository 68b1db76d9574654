"""`decowam-replay`: the paper's open-loop replay protocol for one or more checkpoints.

    decowam-replay --dataset-root DATA --repo-id NAME --split box_val \\
        --checkpoint "FastWAM=outputs/stage1/checkpoints/last/pretrained_model" \\
        --checkpoint "DECOWAM=outputs/stage2/checkpoints/last/pretrained_model" --output outputs/replay

The first checkpoint is the reference the table's relative changes are taken against.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..configuration_decowam import DecowamConfigError
from ..evaluation.protocol import compare
from ..evaluation.replay import DEFAULT_SEED


def named_checkpoint(text: str) -> tuple[str, str]:
    """`NAME=PATH` (or a bare PATH, named by itself) -> (name, local path or Hub id)."""
    name, sep, path = text.partition("=")
    if not sep:
        name, path = text, text
    if not name or not path:
        raise argparse.ArgumentTypeError(f"--checkpoint {text!r} must be NAME=PATH or PATH.")
    return name, path


def episode_list(text: str) -> list[int]:
    try:
        return [int(e) for e in text.split(",") if e.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--episodes {text!r} must be comma-separated integers.") from None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="decowam-replay", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", required=True, type=Path, help="the LeRobotDataset to replay on")
    parser.add_argument("--repo-id", required=True, help="the dataset's repo id")
    which = parser.add_mutually_exclusive_group(required=True)
    which.add_argument("--split", help="a split of the converter's meta/armdog/splits.json, e.g. box_val")
    which.add_argument("--episodes", type=episode_list, help="comma-separated episode indices")
    parser.add_argument(
        "--checkpoint", action="append", required=True, type=named_checkpoint, help="NAME=PATH, repeatable"
    )
    parser.add_argument("--output", required=True, type=Path, help="folder for replay.json, replay.md and plots")
    parser.add_argument("--samples", type=int, default=16, help="samples spread evenly over the episodes")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument(
        "--seed", type=int, default=DEFAULT_SEED, help="the sampling noise, the same for every checkpoint"
    )
    parser.add_argument("--no-video", action="store_true", help="action metrics only (skips frame prediction)")
    parser.add_argument("--device", help="override the checkpoints' device, e.g. cpu")
    args = parser.parse_args(argv)
    checkpoints = dict(args.checkpoint)
    if len(checkpoints) != len(args.checkpoint):
        parser.error("each --checkpoint needs its own name")
    try:
        compare(
            checkpoints,
            args.dataset_root,
            args.repo_id,
            args.output,
            episodes=args.episodes,
            split=args.split,
            samples=args.samples,
            batch_size=args.batch_size,
            seed=args.seed,
            with_video=not args.no_video,
            device=args.device,
        )
    except (ValueError, DecowamConfigError, FileNotFoundError) as exc:
        print(f"decowam-replay: {exc}", file=sys.stderr)
        return 2
    print((args.output / "replay.md").read_text())
    print(f"Wrote {args.output / 'replay.json'}, {args.output / 'replay.md'} and plots to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
