"""Stage-2 training step against Stage-1 full training at the same config: time and peak memory.

    python benchmarks/bench_stage2.py --preset small --steps 12 --batch 4

Each stage runs in its own process (peak resident memory is per process), twice,
alternating, so both see the same machine conditions.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

import psutil
import torch


def run_stage(stage: int, preset: str, steps: int, batch: int) -> dict:
    from lerobot_decowam.configuration_decowam import DecowamConfig
    from lerobot_decowam.modeling_decowam import DecowamPolicy

    torch.manual_seed(0)
    config = DecowamConfig(preset=preset, stage=stage, backbone_embedded=stage == 2, device="cpu")
    policy = DecowamPolicy(config).train()
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-4)
    height, width = config.image_size
    sample = {
        "observation.images.image": torch.rand(batch, config.model_video_frames, 3, height, width),
        "observation.state": torch.randn(batch, config.model_video_frames, config.proprio_dim),
        "action": torch.randn(batch, config.action_horizon, config.action_dim),
        "action_is_pad": torch.zeros(batch, config.action_horizon, dtype=torch.bool),
        "task": ["pick up the box"] * batch,
    }
    policy.forward(sample)  # encodes the prompt once, outside the timed steps
    rss_before = psutil.Process().memory_info().rss
    times = []
    for _ in range(steps):
        start = time.perf_counter()
        loss, _ = policy.forward(sample)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        times.append(time.perf_counter() - start)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "stage": stage,
        "trainable_m": sum(p.numel() for p in policy.get_optim_params()) / 1e6,
        "step_s": statistics.median(times[2:]),
        "peak_rss_mb": peak / 2**20,
        "training_rss_increase_mb": (peak - rss_before) / 2**20,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--steps", type=int, default=12)
    parser.add_argument("--batch", type=int, default=4)
    parser.add_argument("--worker-stage", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker_stage:
        print(json.dumps(run_stage(args.worker_stage, args.preset, args.steps, args.batch)))
        return
    runs: dict[int, list[dict]] = {1: [], 2: []}
    for stage in (1, 2, 1, 2):
        out = subprocess.run(
            [
                sys.executable,
                __file__,
                "--worker-stage",
                str(stage),
                "--preset",
                args.preset,
                "--steps",
                str(args.steps),
                "--batch",
                str(args.batch),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        runs[stage].append(json.loads(out.stdout.strip().splitlines()[-1]))
    best = {stage: min(r, key=lambda x: x["step_s"]) for stage, r in runs.items()}
    step = {s: statistics.median(x["step_s"] for x in r) for s, r in runs.items()}
    peak = {s: statistics.median(x["peak_rss_mb"] for x in r) for s, r in runs.items()}
    increase = {s: statistics.median(x["training_rss_increase_mb"] for x in r) for s, r in runs.items()}
    print(
        json.dumps(
            {
                "preset": args.preset,
                "batch": args.batch,
                "runs": runs,
                "trainable_m": {s: best[s]["trainable_m"] for s in best},
                "stage2_over_stage1_step_time": step[2] / step[1],
                "stage2_over_stage1_peak_rss": peak[2] / peak[1],
                "stage2_over_stage1_training_rss_increase": increase[2] / max(increase[1], 1e-9),
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
