"""Training steps per second of the closed-loop recipe under each CPU layout, in the same run.

    python benchmarks/bench_training_layout.py --dataset-root DATA --repo-id NAME [--steps 300] [--rounds 2]
        [--set FIELD=VALUE ...]

Builds the recipe's latent cache once, then alternates `lerobot-train` runs of the closed-loop
recipe (the short task's best: hidden base velocity, 24 actions, 25 frames, each camera encoded
alone; `--set` replaces it) from that cache under each layout of `LAYOUTS`: FastWAM's unfused
AdamW or the fused one (`--policy.optimizer_fused`), two intra-op threads or one
(`OMP_NUM_THREADS=1`), and the dataloader worker decoding with PyAV or torchcodec. A step's time
is LeRobot's own `updt_s + data_s` after the first logged interval (`bench_training_speed.py`);
the table gives the median over rounds and each layout's steps per second against the first.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_training_speed import train
from common import field_option

FIELDS = {
    "preset": "tiny",
    "image_size": "[64,128]",
    "n_action_steps": "8",
    "optimizer_lr": "3e-4",
    "hidden_state_indices": "[7,8,9]",
    "action_horizon": "24",
    "num_video_frames": "25",
    "encode_cameras_separately": "true",
}
# (name, dataloader workers, extra `lerobot-train` arguments, extra environment); the first is the
# baseline, the closed-loop recipe's layout before the fused optimizer.
ONE_THREAD = {"OMP_NUM_THREADS": "1"}
LAYOUTS = [
    ("unfused AdamW, 2 threads, 1 worker", 1, ["--policy.optimizer_fused=false"], {}),
    ("fused AdamW, 2 threads, 1 worker", 1, [], {}),
    ("fused AdamW, 2 threads, 0 workers", 0, [], {}),
    ("fused AdamW, 1 thread, 1 worker", 1, [], ONE_THREAD),
    ("fused AdamW, 1 thread, 1 worker, torchcodec", 1, ["--dataset.video_backend=torchcodec"], ONE_THREAD),
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True, type=Path)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--set", dest="fields", action="append", type=field_option, default=[])
    args = parser.parse_args()
    fields = dict(args.fields) or FIELDS
    sets = [option for key, value in fields.items() for option in ("--set", f"{key}={value}")]
    built = subprocess.run(
        [sys.executable, "-m", "lerobot_decowam.cli.cache_latents", "--dataset-root", str(args.dataset_root),
         "--repo-id", args.repo_id, *sets],
        capture_output=True, text=True,
    )  # fmt: skip
    if built.returncode != 0:
        sys.exit(built.stderr[-3000:])
    cache = Path(built.stdout.strip().split("--policy.latent_cache=")[-1])
    recipe = ["--policy.type=decowam", *(f"--policy.{key}={value}" for key, value in fields.items()), "--batch_size=8"]
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for round_ in range(args.rounds):
            for index, (name, workers, extra, env) in enumerate(LAYOUTS):
                out = Path(tmp) / f"{round_}-{index}"
                seconds = train(args, workers, cache, out, [*recipe, *extra], env)
                times.setdefault(name, []).append(seconds)
                print(f"round {round_ + 1}, {name}: {seconds:.3f} s per step", flush=True)
    medians = {name: statistics.median(values) for name, values in times.items()}
    baseline = medians[LAYOUTS[0][0]]
    print("| layout | s per step | steps/s against the first |")
    print("|---|---:|---:|")
    for name, seconds in medians.items():
        print(f"| {name} | {seconds:.3f} | {baseline / seconds:.2f}x |")
    print(json.dumps({"fields": fields, "step_seconds": times}))


if __name__ == "__main__":
    main()
