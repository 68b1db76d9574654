#!/usr/bin/env python
"""Convert a folder of ARMDOG raw HDF5 episodes into a LeRobotDataset v3.

    python converters/armdog_to_lerobot.py --raw-root RAW --output-root OUT --repo-id NAME

Exit codes: 0 when at least one episode was converted, 1 when none could be, 2 for bad
arguments. See docs/armdog_conversion.md for the output, the thresholds and sharding.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from a checkout without installing

from lerobot_decowam.armdog.faults import Thresholds  # noqa: E402  (light: argument errors come back fast)

DEFAULTS = Thresholds()
# One flag per numeric `Thresholds` field, named after it (`max_gap_s` -> `--max-gap-s`).
THRESHOLD_HELP = {
    "max_gap_s": "longest stream gap repaired, longer is quarantined as dropout",
    "gap_factor": "an interval over this many median periods is a gap",
    "max_nonfinite_s": "longest NaN/Inf burst repaired",
    "max_staleness_s": "oldest camera frame allowed at a grid time",
    "min_seconds": "shortest aligned episode kept",
}


def _image_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--image-size must be HxW with positive integers, got {text!r}") from None
    if h <= 0 or w <= 0:
        raise argparse.ArgumentTypeError(f"--image-size must be HxW with positive integers, got {text!r}")
    return h, w


def _shard(text: str) -> tuple[int, int]:
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must be i/n with 0 <= i < n, got {text!r}") from None
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"--shard must be i/n with 0 <= i < n, got {text!r}")
    return i, n


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--raw-root", type=Path, help="folder of <task_folder>/<episode>.hdf5 files")
    p.add_argument("--output-root", type=Path, required=True, help="dataset folder to create")
    p.add_argument("--repo-id", required=True, help="dataset name, e.g. user/armdog")
    p.add_argument("--fps", type=int, default=15, help="output frame rate (default 15)")
    p.add_argument("--workers", type=int, default=1, help="parallel worker processes (default 1)")
    p.add_argument("--splits", type=Path, help="YAML mapping split name -> list of task-folder globs")
    p.add_argument("--image-size", type=_image_size, help="resize every camera to HxW (default: native)")
    p.add_argument("--depth", action="store_true", help="also write depth videos of cameras that have depth")
    p.add_argument(
        "--object-in-state",
        action="store_true",
        help="put /object/position (the tracked object in the base frame) into state channels 10-12",
    )
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --output-root")
    p.add_argument("--shard", type=_shard, help="convert only shard i of n (i/n) and stop before merging")
    p.add_argument(
        "--merge-shards",
        type=Path,
        nargs="+",
        metavar="SHARD_ROOT",
        help="merge shard outputs into --output-root instead of converting",
    )
    p.add_argument("--push-to-hub", action="store_true", help="upload the finished dataset to the Hub")
    p.add_argument("--text-encoder", default="tiny", help="task embedding preset, or 'none' (default tiny)")
    p.add_argument("--license", default="cc-by-4.0", help="license id written into the dataset card")
    p.add_argument("--keep-parts", action="store_true", help="keep the per-episode parts after merging")
    t = p.add_argument_group("repair and quarantine thresholds")
    for name, help_text in THRESHOLD_HELP.items():
        default = getattr(DEFAULTS, name)
        t.add_argument(
            f"--{name.replace('_', '-')}", type=float, default=default, help=f"{help_text} (default {default})"
        )
    t.add_argument(
        "--no-frozen-check",
        action="store_true",
        help="keep byte-identical consecutive samples of real sensors instead of dropping them",
    )
    v = p.add_argument_group("video encoding")
    v.add_argument("--vcodec", default="libsvtav1", help="video codec (default libsvtav1, LeRobot's default)")
    v.add_argument("--crf", type=int, help="codec quality (default: LeRobot's)")
    v.add_argument("--preset", help="codec speed preset, e.g. ultrafast for h264 (default: LeRobot's)")
    v.add_argument("--gop", type=int, help="keyframe interval (default: LeRobot's)")
    v.add_argument(
        "--encoder-threads", type=int, help="encoder threads per worker (default: the codec's choice, all cores)"
    )
    return p


def config_from_args(args: argparse.Namespace):
    from lerobot_decowam.armdog.convert import ConvertConfig
    from lerobot_decowam.armdog.writer import VideoOptions

    preset = int(args.preset) if args.preset is not None and args.preset.isdigit() else args.preset
    return ConvertConfig(
        raw_root=args.raw_root,
        output_root=args.output_root,
        repo_id=args.repo_id,
        fps=args.fps,
        workers=args.workers,
        splits=args.splits,
        image_size=args.image_size,
        depth=args.depth,
        object_in_state=args.object_in_state,
        resume=args.resume,
        shard=args.shard,
        text_encoder=args.text_encoder,
        license=args.license,
        keep_parts=args.keep_parts,
        thresholds=Thresholds(
            **{name: getattr(args, name) for name in THRESHOLD_HELP}, frozen_check=not args.no_frozen_check
        ),
        video=VideoOptions(
            vcodec=args.vcodec, crf=args.crf, preset=preset, gop=args.gop, encoder_threads=args.encoder_threads
        ),
    )


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.merge_shards is None and args.raw_root is None:
        parser.error("--raw-root is required unless --merge-shards is given")
    if args.shard is not None and args.push_to_hub:
        parser.error("--push-to-hub needs a merged dataset; push after --merge-shards")
    from lerobot_decowam.armdog.convert import ConversionError, convert

    try:
        config = config_from_args(args)
        if args.merge_shards is not None:
            from lerobot_decowam.armdog.merge import merge_parts

            summary = merge_parts(args.merge_shards, config)
        else:
            summary = convert(config)
    except ConversionError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    state = "merged into" if summary.merged else "converted as a shard in"
    print(
        f"{summary.converted} of {summary.inputs} episodes {state} {args.output_root} ({summary.frames} frames, "
        f"{summary.quarantined} quarantined, {summary.seconds:.1f} s)."
    )
    if summary.reconverted:
        print(f"converted again because their file changed: {', '.join(summary.reconverted)}.")
    if summary.gone:
        print(f"left out because their file is gone: {', '.join(summary.gone)}.")
    if not summary.ok:
        return 1
    if args.push_to_hub and summary.merged:
        from lerobot_decowam.armdog.hub import push_or_report

        return push_or_report(args.output_root, args.repo_id)
    return 0


if __name__ == "__main__":
    sys.exit(main())
