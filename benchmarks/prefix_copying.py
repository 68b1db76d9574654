"""How much of its given actions a checkpoint trained for the delay copies into the rest of its chunk.

    python benchmarks/prefix_copying.py --checkpoint NAME=CKPT [--checkpoint NAME=CKPT ...]
        --dataset-root DATA [--repo-id local/armdog_sim_bench] [--split val] [--samples 64]
        [--delay 3] [--shift 1.0] [--work outputs/bench/prefix_copying]

For each checkpoint (trained with `--policy.executed_prefix_max`), on `--samples` frames spread over
the held-out `--split` of the dataset, the chunk is planned with the recorded first `--delay` actions
given, then again on the same noise with the arm's channels, then the base velocity's, of those
actions shifted by `--shift` standard deviations (`lerobot_decowam/evaluation/prefix_copying.py`).
Writes `results.json`, `results.md` (the copy ratio over the actions executed after the delay, per
channel group, and the A-MSE of those actions planned with nothing given and with the recorded ones
given, beside the mean action's) and `copy_ratio.png` (the ratio at every action of the chunk) into
`--work`. A ratio near 1 for the base of a policy that does not observe its base velocity says it
takes that velocity from the given actions rather than from what it sees.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import REPO  # noqa: E402

from lerobot_decowam.evaluation.prefix_copying import prefix_copying  # noqa: E402
from lerobot_decowam.evaluation.protocol import split_episodes  # noqa: E402
from lerobot_decowam.evaluation.replay import load_policy, load_replay_dataset, replay_samples  # noqa: E402


def named_checkpoint(text: str) -> tuple[str, Path]:
    name, sep, path = text.partition("=")
    if not sep or not name or not Path(path, "config.json").is_file():
        raise argparse.ArgumentTypeError(f"expected NAME=PATH to a pretrained_model folder, got {text!r}")
    return name, Path(path)


def executed_ratio(ratio: list[float], delay: int, steps: int) -> float:
    """The mean copy ratio over the actions executed after the delay (`delay` to `delay + steps`)."""
    return float(np.mean(ratio[delay : delay + steps]))


def table(results: dict[str, dict], steps: dict[str, int]) -> list[str]:
    lines = [
        "| checkpoint | copy ratio, arm | copy ratio, base | A-MSE, nothing given | A-MSE, recorded given | "
        "A-MSE, mean action |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, result in results.items():
        ratios = [executed_ratio(result["ratio"][group], result["delay"], steps[name]) for group in ("arm", "base")]
        mse = result["executed_mse"]
        lines.append(
            f"| {name} | {ratios[0]:.2f} | {ratios[1]:.2f} | {mse['none']:.3f} | {mse['recorded']:.3f} | "
            f"{mse['mean_action']:.3f} |"
        )
    return lines


def plot(results: dict[str, dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharey=True)
    for axis, group in zip(axes, ("arm", "base"), strict=True):
        for name, result in results.items():
            axis.plot(result["ratio"][group], marker=".", label=name)
        delay = next(iter(results.values()))["delay"]
        axis.axvspan(-0.5, delay - 0.5, color="0.9", label="given actions")
        axis.axhline(0, color="0.5", linewidth=0.8)
        axis.set_title(f"{group}: planned shift / given shift")
        axis.set_xlabel("action of the chunk")
    axes[0].set_ylabel("copy ratio")
    axes[1].legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=named_checkpoint, action="append", required=True, metavar="NAME=CKPT")
    parser.add_argument("--dataset-root", type=Path, required=True)
    parser.add_argument("--repo-id", default="local/armdog_sim_bench")
    parser.add_argument("--split", default="val")
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--delay", type=int, default=3, help="given actions (3: 0.18 s at 15 Hz)")
    parser.add_argument("--shift", type=float, default=1.0, help="in the action's standard deviations")
    parser.add_argument("--work", type=Path, default=REPO / "outputs" / "bench" / "prefix_copying")
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    episodes, _ = split_episodes(args.dataset_root, args.split)
    results, steps = {}, {}
    for name, checkpoint in args.checkpoint:
        policy, preprocessor, _ = load_policy(checkpoint, device="cpu")
        dataset = load_replay_dataset(args.dataset_root, args.repo_id, policy.config)
        indices = replay_samples(dataset, episodes, args.samples, policy.config.action_horizon)
        try:
            measured = prefix_copying(policy, preprocessor, [dataset[i] for i in indices], args.delay, args.shift)
        except ValueError as error:
            sys.exit(f"{name}: {error}")
        results[name], steps[name] = measured.as_dict(), policy.config.n_action_steps
        print(name, json.dumps(results[name]["executed_mse"]), flush=True)
    (args.work / "results.json").write_text(json.dumps({"split": args.split, "results": results}, indent=1))
    lines = table(results, steps)
    (args.work / "results.md").write_text("\n".join(lines) + "\n")
    plot(results, args.work / "copy_ratio.png")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
