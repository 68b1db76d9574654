"""`decowam-export`: one self-contained checkpoint from a Stage-2 checkpoint and its backbone."""

from __future__ import annotations

import argparse

from ..export import export_self_contained


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="decowam-export", description=__doc__)
    parser.add_argument("--checkpoint", required=True, help="Stage-2 checkpoint directory (pretrained_model)")
    parser.add_argument("--output", required=True, help="directory to write the self-contained checkpoint to")
    parser.add_argument("--deployment", action="store_true", help="leave out the training-only teacher and heads")
    args = parser.parse_args(argv)
    out = export_self_contained(args.checkpoint, args.output, deployment=args.deployment)
    print(f"Wrote self-contained checkpoint to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
