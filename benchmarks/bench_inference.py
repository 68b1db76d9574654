"""Action-chunk latency of DECOWAM against LeRobot's FastWAM, and batched against one-sample sampling.

    python benchmarks/bench_inference.py --preset small --repeats 15

Both policies share the preset's backbone size; DECOWAM runs Stage 2 with all
four paths on (random weights: timing does not depend on their values).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import interleaved_medians  # noqa: E402

from lerobot_decowam.backbone.fastwam_baseline import offline_fastwam_policy  # noqa: E402
from lerobot_decowam.configuration_decowam import DecowamConfig  # noqa: E402
from lerobot_decowam.modeling_decowam import DecowamPolicy  # noqa: E402


def observation(config: DecowamConfig, batch: int) -> dict:
    height, width = config.image_size
    return {
        "observation.images.image": torch.rand(batch, 3, height, width),
        "observation.state": torch.randn(batch, config.proprio_dim),
        "task": ["pick up the box"] * batch,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--preset", default="small")
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--batch", type=int, default=8)
    args = parser.parse_args()
    torch.manual_seed(0)

    config = DecowamConfig(preset=args.preset, stage=2, backbone_embedded=True, device="cpu")
    decowam = DecowamPolicy(config).eval()
    with torch.no_grad():
        for p in decowam.model.paths.parameters():
            p.normal_(0.0, 0.02)
    fastwam = offline_fastwam_policy(config).eval()
    decowam.load_state_dict(fastwam.state_dict(), strict=False)

    one = observation(config, 1)
    many = observation(config, args.batch)
    # Warm the prompt caches so every call measures sampling, not first-time text encoding.
    decowam.predict_action_chunk(many)

    latency = interleaved_medians(
        {
            "fastwam": lambda: fastwam.predict_action_chunk(one),
            "decowam": lambda: decowam.predict_action_chunk(one),
        },
        repeats=args.repeats,
    )
    samples = [
        {k: (v[i : i + 1] if torch.is_tensor(v) else v[i : i + 1]) for k, v in many.items()} for i in range(args.batch)
    ]
    throughput = interleaved_medians(
        {
            "fastwam_loop": lambda: fastwam.predict_action_chunk(many),
            "decowam_loop": lambda: [decowam.predict_action_chunk(s) for s in samples],
            "decowam_batched": lambda: decowam.predict_action_chunk(many),
        },
        repeats=max(3, args.repeats // 3),
    )
    result = {
        "preset": args.preset,
        "threads": torch.get_num_threads(),
        "latency_ms": {k: 1e3 * v for k, v in latency.items()},
        "decowam_over_fastwam_latency": latency["decowam"] / latency["fastwam"] - 1.0,
        f"batch{args.batch}_seconds": throughput,
        "batched_speedup_vs_fastwam_loop": throughput["fastwam_loop"] / throughput["decowam_batched"],
        "batched_speedup_vs_decowam_loop": throughput["decowam_loop"] / throughput["decowam_batched"],
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
