"""`decowam-average-checkpoints`: one checkpoint holding the mean weights of several of one run."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..weight_averaging import AveragingError, average_checkpoints, last_checkpoints


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="decowam-average-checkpoints", description=__doc__)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoints", type=Path, nargs="+", help="pretrained_model directories, oldest first")
    source.add_argument("--run", type=Path, help="a lerobot-train output directory")
    parser.add_argument("--last", type=int, default=4, help="with --run: how many of its last checkpoints")
    parser.add_argument("--output", type=Path, required=True, help="the new pretrained_model directory")
    args = parser.parse_args(argv)
    try:
        sources = args.checkpoints or last_checkpoints(args.run, args.last)
        out = average_checkpoints(sources, args.output)
    except AveragingError as error:
        print(f"decowam-average-checkpoints: {error}", file=sys.stderr)
        return 2
    print(f"Wrote the mean of {len(sources)} checkpoints ({', '.join(str(s) for s in sources)}) to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
