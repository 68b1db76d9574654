"""Action-chunk latency with the compiled action step (`compile_sampler`) against eager sampling.

    python benchmarks/bench_compiled_sampler.py --preset tiny --repeats 9
    python benchmarks/bench_compiled_sampler.py --preset paper --device cuda --dtype bfloat16

Both policies hold the same weights (Stage 2, all four paths on, random weights: timing does not
depend on their values; at `paper` the frozen parts are of kind `random`, so nothing is downloaded).
The first compiled call compiles; its time is reported apart. `benchmarks/gpu_suite.py` runs the
same comparison as its `compiled_sampler` section. Also reports the largest action
difference between the two, which the compiled step must keep within float tolerance.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import interleaved_medians, suite_config, synchronize  # noqa: E402

from lerobot_decowam.modeling_decowam import DecowamPolicy  # noqa: E402


def build(args: argparse.Namespace, **overrides) -> DecowamPolicy:
    config = suite_config(args.preset, 2, args.device, args.dtype, **overrides)
    with torch.device(args.device):  # a full-size model never passes through host memory in fp32
        return DecowamPolicy(config).eval()


def measure(args: argparse.Namespace) -> dict:
    """The comparison for `args` (`preset`, `device`, `dtype`, `backend`, `repeats`), JSON-ready."""
    torch.manual_seed(0)
    eager = build(args)
    with torch.no_grad():
        for parameter in eager.model.paths.parameters():
            parameter.normal_(0.0, 0.02)
    compiled = build(args, compile_sampler=True, compile_backend=args.backend)
    compiled.load_state_dict(eager.state_dict())
    height, width = eager.config.image_size
    observation = {
        "observation.images.image": torch.rand(1, 3, height, width, device=args.device),
        "observation.state": torch.randn(1, eager.config.proprio_dim, device=args.device),
        "task": ["pick up the red cube and put it on the green disk"],
    }
    reference = eager.predict_action_chunk(observation)  # the first call of each also encodes the prompt
    start = time.perf_counter()
    first = compiled.predict_action_chunk(observation)
    synchronize(args.device)
    compile_s = time.perf_counter() - start

    def timed(policy: DecowamPolicy):
        def call() -> None:
            policy.predict_action_chunk(observation)
            synchronize(args.device)

        return call

    latency = interleaved_medians({"eager": timed(eager), "compiled": timed(compiled)}, repeats=args.repeats)
    return {
        "preset": args.preset,
        "device": args.device,
        "dtype": args.dtype,
        "backend": args.backend,
        "threads": torch.get_num_threads(),
        "first_compiled_call_s": compile_s,
        "latency_ms": {name: 1e3 * seconds for name, seconds in latency.items()},
        "speedup": latency["eager"] / latency["compiled"],
        "max_action_difference": float((first - reference).abs().max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="tiny")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--dtype", default="float32")
    parser.add_argument("--backend", default="inductor")
    parser.add_argument("--repeats", type=int, default=9)
    print(json.dumps(measure(parser.parse_args()), indent=1))


if __name__ == "__main__":
    main()
