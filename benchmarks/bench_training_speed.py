"""Training steps per second through `lerobot-train`, with and without a latent cache, in the same run.

    python benchmarks/bench_training_speed.py --dataset-root DATA --repo-id NAME [--steps 80] [--rounds 2]

Builds the cache once (`decowam-cache-latents`, timed), then alternates `lerobot-train` runs of the
same tiny recipe without and with `--policy.latent_cache`, each with `--num_workers` 0 and 1. A
step's time is LeRobot's own `updt_s + data_s`, averaged over the logged intervals after the
first (warm-up) one; the table gives the median over rounds and the ratio to the uncached run with
the same workers.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RECIPE = ["--policy.type=decowam", "--policy.preset=tiny", "--policy.image_size=[64,128]", "--batch_size=8"]
FIELDS = re.compile(r"updt_s:([\d.]+) data_s:([\d.]+)")


def step_seconds(log: str) -> float:
    intervals = [float(u) + float(d) for u, d in FIELDS.findall(log.replace("\r", "\n"))]
    if len(intervals) < 2:
        raise RuntimeError(f"lerobot-train logged {len(intervals)} intervals; raise --steps.\n{log[-2000:]}")
    return statistics.mean(intervals[1:])


def train(
    args, workers: int, cache: Path | None, out: Path, recipe: list[str] = RECIPE, env: dict[str, str] | None = None
) -> float:
    """Seconds per step of one `lerobot-train` run of `recipe` (with `env` added to the environment)."""
    command = [
        sys.executable, "-m", "lerobot.scripts.lerobot_train", f"--dataset.repo_id={args.repo_id}",
        f"--dataset.root={args.dataset_root}", "--dataset.video_backend=pyav", *recipe, "--policy.device=cpu",
        "--policy.push_to_hub=false", f"--num_workers={workers}", "--wandb.enable=false",
        f"--steps={args.steps}", f"--log_freq={args.steps // 4}", f"--save_freq={10 * args.steps}",
        f"--output_dir={out}",
    ]  # fmt: skip
    if cache is not None:
        command.append(f"--policy.latent_cache={cache}")
    result = subprocess.run(
        command, capture_output=True, text=True, env={**os.environ, "HF_HUB_OFFLINE": "1", **(env or {})}
    )
    if result.returncode != 0:
        sys.exit(result.stderr[-3000:])
    return step_seconds(result.stdout + result.stderr)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True, type=Path)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--steps", type=int, default=80)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    built = subprocess.run(
        [sys.executable, "-m", "lerobot_decowam.cli.cache_latents", "--dataset-root", str(args.dataset_root),
         "--repo-id", args.repo_id, "--set", "preset=tiny", "--set", "image_size=[64,128]"],
        capture_output=True, text=True,
    )  # fmt: skip
    if built.returncode != 0:
        sys.exit(built.stderr[-3000:])
    cache = Path(built.stdout.strip().split("--policy.latent_cache=")[-1])
    cache_seconds = time.perf_counter() - started
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            for workers in (0, 1):
                for cached in (False, True):
                    name = f"workers={workers} {'cached' if cached else 'decoded'}"
                    out = Path(tmp) / f"{round_}-{workers}-{int(cached)}"
                    times.setdefault(name, []).append(train(args, workers, cache if cached else None, out))
    medians = {name: statistics.median(values) for name, values in times.items()}
    baseline = medians["workers=0 decoded"]
    print(f"cache built in {cache_seconds:.0f} s ({cache.stat().st_size / 1e6:.0f} MB)")
    print("| run | s per step | steps/s vs decoded, 0 workers | vs decoded, same workers |")
    print("|---|---:|---:|---:|")
    for name, seconds in medians.items():
        same = medians[name.replace("cached", "decoded")]
        print(f"| {name} | {seconds:.3f} | {baseline / seconds:.2f}x | {same / seconds:.2f}x |")
    print(json.dumps({"cache_seconds": cache_seconds, "step_seconds": times}))


if __name__ == "__main__":
    main()
