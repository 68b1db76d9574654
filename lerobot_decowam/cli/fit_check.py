"""`decowam-fit-check`: can a fresh Stage-1 model fit one recorded episode? (see `evaluation/fit_check.py`)

    decowam-fit-check --dataset-root DATA --repo-id NAME --episode 0 --steps 1600 --output outputs/fit_check

Writes `fit_check.json` (the replay curve and every loss term per step) and `fit_check.png`, and
exits 1 when the last replayed A-MSE is above `--goal` times that of always predicting the mean
action. `--set FIELD=JSON` overrides a field of the `tiny` DECOWAM config (repeatable).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..configuration_decowam import DecowamConfig, DecowamConfigError
from ..evaluation.fit_check import fit_episode
from ..evaluation.plots import plot_learning_curves
from .overrides import config_override


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="decowam-fit-check", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", required=True, type=Path)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--frames", type=int, help="fit only the episode's first FRAMES samples")
    parser.add_argument("--steps", type=int, default=1600)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--eval-every", type=int, default=100)
    parser.add_argument("--goal", type=float, default=0.1, help="pass below this A-MSE / mean-action A-MSE")
    parser.add_argument("--set", dest="overrides", action="append", default=[], type=config_override)
    parser.add_argument("--output", required=True, type=Path)
    args = parser.parse_args(argv)
    fields = {"preset": "tiny", "device": "cpu", "push_to_hub": False, **dict(args.overrides)}
    try:
        config = DecowamConfig(**fields)
        curve = fit_episode(
            args.dataset_root,
            args.repo_id,
            config,
            episode=args.episode,
            steps=args.steps,
            batch_size=args.batch_size,
            frames=args.frames,
            eval_every=args.eval_every,
        )
    except (ValueError, TypeError, DecowamConfigError, FileNotFoundError) as exc:
        print(f"decowam-fit-check: {exc}", file=sys.stderr)
        return 2
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "fit_check.json").write_text(json.dumps({"config": fields, **curve.as_dict()}, indent=1))
    plot_learning_curves(
        curve.steps,
        {"A-MSE / mean-action A-MSE": curve.relative_a_mse, "roughness / 10": [r / 10 for r in curve.a_roughness]},
        {k: v for k, v in curve.losses.items() if k.startswith("loss")},
        args.output / "fit_check.png",
        goal=args.goal,
    )
    final, roughness = curve.relative_a_mse[-1], curve.a_roughness[-1]
    verdict = "passed" if final < args.goal else "failed"
    print(
        f"episode {curve.episode}, {args.steps} steps: replayed A-MSE {final:.3f} of the mean action's "
        f"(goal < {args.goal:g}), roughness {roughness:.2f}: {verdict}. Wrote {args.output}/fit_check.{{json,png}}"
    )
    return 0 if final < args.goal else 1


if __name__ == "__main__":
    raise SystemExit(main())
