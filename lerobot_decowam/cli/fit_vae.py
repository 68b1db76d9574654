"""`decowam-fit-vae`: fit the `tiny` preset's VAE to a dataset so predicted frames decode to images."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..backbone.fit_vae import dataset_clips, fit_tiny_vae, save_fitted_vae
from ..evaluation.protocol import split_episodes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="decowam-fit-vae", description=__doc__)
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--output", type=Path, required=True, help="folder to write `vae/` into")
    parser.add_argument("--image-size", default="64x64", help="HxW the policy sees (the tiny preset's is 64x64)")
    parser.add_argument("--frames", type=int, default=9, help="frames per clip (the policy's model frames)")
    parser.add_argument("--stride", type=int, default=6, help="dataset frames between clip frames")
    parser.add_argument("--split", help="fit on this split of the converter's meta/armdog/splits.json only")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--lr", type=float, default=2e-3)
    args = parser.parse_args(argv)
    height, width = (int(v) for v in args.image_size.lower().split("x"))
    try:
        episodes = None if args.split is None else split_episodes(args.dataset_root, args.split)[0]
    except ValueError as exc:
        print(f"decowam-fit-vae: {exc}", file=sys.stderr)
        return 2
    started = time.perf_counter()
    clips = dataset_clips(args.dataset_root, args.repo_id, (height, width), args.frames, args.stride, episodes)
    vae, losses = fit_tiny_vae(clips, steps=args.steps, batch_size=args.batch_size, lr=args.lr)
    save_fitted_vae(vae, clips, args.output)
    tail = losses[-max(1, len(losses) // 10) :]
    summary = {
        "clips": len(clips),
        "first_loss": losses[0],
        "final_loss": sum(tail) / len(tail),
        "seconds": round(time.perf_counter() - started),
    }
    (args.output / "fit_vae.json").write_text(json.dumps({**summary, "losses": losses}, indent=1))
    print(json.dumps(summary))
    print(f"use it with --policy.vae_kind=pretrained --policy.vae_model_id={args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
