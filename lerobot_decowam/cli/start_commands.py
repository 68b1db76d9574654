"""`decowam-start-commands`: whether checkpoints' base commands follow what their cameras see.

    decowam-start-commands --dataset-root DATA --repo-id NAME --episodes 0-79 \\
        --checkpoint "3000=outputs/s1/checkpoints/003000/pretrained_model" --output outputs/start

For every episode, the mean command of each `base_*` action channel over the first `--steps` actions
predicted at the episode's first frame, fitted on the recorded one (see `evaluation.start_commands`).
Writes start_commands.json, start_commands.md and start_commands.png (predicted against recorded).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from ..configuration_decowam import DecowamConfigError
from ..evaluation.plots import plot_start_commands
from ..evaluation.protocol import checkpoint_config, split_episodes
from ..evaluation.replay import DEFAULT_SEED, load_policy, load_replay_dataset
from ..evaluation.start_commands import base_channels, fit_channel, start_commands
from .checkpoint_args import add_checkpoints_on_episodes, checked_checkpoints


def markdown(fits: dict[str, list], episodes: int, steps: int, constant: list[str]) -> str:
    lines = [
        f"Base commands at the first frame of {episodes} episodes, mean of the first {steps} actions "
        "(gain: slope of predicted on recorded; 1 follows the images in full, 0 ignores them)",
        "",
        "| checkpoint | channel | gain | correlation | bias | predicted std | recorded std |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for name, channel_fits in fits.items():
        for f in channel_fits:
            lines.append(
                f"| {name} | {f.channel} | {f.gain:.2f} | {f.correlation:+.2f} | {f.bias:+.3f} "
                f"| {f.predicted_std:.3f} | {f.recorded_std:.3f} |"
            )
    if constant:
        lines += ["", f"Left out, recorded alike at every episode's start: {', '.join(constant)}."]
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace, checkpoints: dict[str, str]) -> dict:
    episodes = split_episodes(args.dataset_root, args.split)[0] if args.split else args.episodes
    if len(episodes) < 2:
        raise ValueError(f"Give at least two episodes to fit commands across, got {episodes}.")
    for name, path in checkpoints.items():
        checkpoint_config(name, path)  # one sentence for a missing or broken checkpoint, before any loading
    fits, points, constant = {}, {}, []
    for name, path in checkpoints.items():
        policy, preprocessor, postprocessor = load_policy(path, args.seed, args.device)
        dataset = load_replay_dataset(args.dataset_root, args.repo_id, policy.config)
        missing = sorted(set(episodes) - set(range(dataset.meta.total_episodes)))
        if missing:
            held = dataset.meta.total_episodes
            raise ValueError(f"Episodes {missing} are not in {args.dataset_root}: it holds {held}.")
        names = dataset.meta.features["action"]["names"]
        channels = base_channels(names)
        torch.manual_seed(args.seed)
        predicted, recorded = start_commands(
            policy, preprocessor, postprocessor, dataset, episodes, args.steps, args.batch_size
        )
        # A channel the recorded episodes all start alike on says nothing about what the policy sees.
        varied = [c for c in channels if recorded[:, c].std() > 0]
        if not varied:
            raise ValueError(f"The recorded {[names[c] for c in channels]} commands start alike in every episode.")
        constant = [names[c] for c in channels if c not in varied]
        fits[name] = [fit_channel(names[c], predicted[:, c], recorded[:, c]) for c in varied]
        points[name] = {names[c]: (predicted[:, c].tolist(), recorded[:, c].tolist()) for c in varied}
    args.output.mkdir(parents=True, exist_ok=True)
    record = {
        "dataset": args.repo_id,
        "episodes": episodes,
        "steps": args.steps,
        "seed": args.seed,
        "checkpoints": {name: str(path) for name, path in checkpoints.items()},
        "constant_channels": constant,
        "fits": {name: [f.as_dict() for f in channel_fits] for name, channel_fits in fits.items()},
        "commands": points,
    }
    (args.output / "start_commands.json").write_text(json.dumps(record, indent=2))
    (args.output / "start_commands.md").write_text(markdown(fits, len(episodes), args.steps, constant))
    plot_start_commands(points, args.output / "start_commands.png")
    return record


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="decowam-start-commands", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_checkpoints_on_episodes(parser, "the LeRobotDataset the episodes are in")
    parser.add_argument("--output", required=True, type=Path, help="folder for start_commands.json, .md and .png")
    parser.add_argument("--steps", type=int, default=15, help="actions averaged per episode (15: one second)")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help="the sampling noise")
    parser.add_argument("--device", help="override the checkpoints' device, e.g. cpu")
    args = parser.parse_args(argv)
    checkpoints = checked_checkpoints(parser, args)
    try:
        run(args, checkpoints)
    except (ValueError, DecowamConfigError, FileNotFoundError) as exc:
        print(f"decowam-start-commands: {exc}", file=sys.stderr)
        return 2
    print((args.output / "start_commands.md").read_text())
    print(f"Wrote start_commands.json, start_commands.md and start_commands.png to {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
