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
from .checkpoint_args import add_checkpoints_on_episodes, checked_checkpoints


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="decowam-replay", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_checkpoints_on_episodes(parser, "the LeRobotDataset to replay on")
    parser.add_argument("--output", required=True, type=Path, help="folder for replay.json, replay.md and plots")
    parser.add_argument("--samples", type=int, default=16, help="samples spread evenly over the episodes")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument(
        "--seed", type=int, default=DEFAULT_SEED, help="the sampling noise, the same for every checkpoint"
    )
    parser.add_argument("--no-video", action="store_true", help="action metrics only (skips frame prediction)")
    parser.add_argument("--device", help="override the checkpoints' device, e.g. cpu")
    args = parser.parse_args(argv)
    checkpoints = checked_checkpoints(parser, args)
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
