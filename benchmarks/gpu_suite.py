"""The full-size figures in one prepared run: chunk latency against LeRobot's FastWAM, batched throughput,
the compiled action sampler against eager, training steps at the largest batch that fits, peak memory,
and the converter's scaling over workers.

    python benchmarks/gpu_suite.py OUT                                          # paper, cuda, bfloat16
    python benchmarks/gpu_suite.py OUT --preset tiny --device cpu --dtype float32 --workers 1,2

At `paper` the frozen parts are of kind `random`: Wan2.2-5B's VAE architecture and task contexts
as wide as UMT5-XXL's, with random weights, so nothing is downloaded; timing and memory do not
depend on the weights' values. DECOWAM runs Stage 2 with all four paths on and the same backbone
weights as LeRobot's own `FastWAMPolicy`, the two called in turn (medians). Each section's
result and wall time go to `OUT/results.json` and `OUT/results.md`; a section that fails is
recorded with its error and the others still run.
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_compiled_sampler import measure as compiled_sampler  # noqa: E402
from common import interleaved_medians, suite_config, synchronize  # noqa: E402

from lerobot_decowam.backbone.fastwam_baseline import offline_fastwam_policy  # noqa: E402
from lerobot_decowam.configuration_decowam import DecowamConfig  # noqa: E402
from lerobot_decowam.modeling_decowam import DecowamPolicy  # noqa: E402

TASK = "pick up the red cube and put it on the green disk"


def config_for(args: argparse.Namespace, stage: int) -> DecowamConfig:
    return suite_config(args.preset, stage, args.device, args.dtype)


def peak_memory_gb(device: str) -> float | None:
    return torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda") else None


def reset_peak(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()


def free(device: str) -> None:
    gc.collect()
    if device.startswith("cuda"):
        torch.cuda.empty_cache()


def observation(config: DecowamConfig, batch: int, device: str) -> dict:
    height, width = config.image_size
    return {
        "observation.images.image": torch.rand(batch, 3, height, width, device=device),
        "observation.state": torch.randn(batch, config.proprio_dim, device=device),
        "task": [TASK] * batch,
    }


def training_sample(config: DecowamConfig, batch: int, device: str) -> dict:
    height, width = config.image_size
    frames = config.model_video_frames
    return {
        "observation.images.image": torch.rand(batch, frames, 3, height, width, device=device),
        "observation.state": torch.randn(batch, frames, config.proprio_dim, device=device),
        "action": torch.randn(batch, config.action_horizon, config.action_dim, device=device),
        "action_is_pad": torch.zeros(batch, config.action_horizon, dtype=torch.bool, device=device),
        "task": [TASK] * batch,
    }


def build(args: argparse.Namespace, factory):
    """Construct on the target device directly: a full-size model never passes through host memory in fp32."""
    with torch.device(args.device):
        return factory()


def inference(args: argparse.Namespace) -> dict:
    torch.manual_seed(0)
    config = config_for(args, stage=2)
    fastwam = build(args, lambda: offline_fastwam_policy(config)).eval()
    decowam = build(args, lambda: DecowamPolicy(config)).eval()
    with torch.no_grad():
        for p in decowam.model.paths.parameters():
            p.normal_(0.0, 0.02)  # the paths start as the identity; non-zero weights make them do their work
    missing, _ = decowam.load_state_dict(fastwam.state_dict(), strict=False)
    assert all(".paths." in key or key.startswith("model.paths") for key in missing), missing[:5]
    device = args.device

    def timed(policy, batch):
        def call():
            with torch.no_grad():
                policy.predict_action_chunk(batch)
            synchronize(device)

        return call

    one, many = observation(config, 1, device), observation(config, args.batch, device)
    samples = [{k: v[i : i + 1] for k, v in many.items()} for i in range(args.batch)]
    timed(decowam, many)()  # encodes the prompt once: every timed call measures sampling
    timed(fastwam, many)()
    latency = interleaved_medians({"fastwam": timed(fastwam, one), "decowam": timed(decowam, one)}, args.repeats)
    throughput = interleaved_medians(
        {
            "decowam_loop": lambda: [timed(decowam, s)() for s in samples],
            "decowam_batched": timed(decowam, many),
        },
        repeats=max(2, args.repeats // 3),
    )
    memory = {}
    for name, batch in (("batch1", one), (f"batch{args.batch}", many)):
        reset_peak(device)
        timed(decowam, batch)()
        memory[name] = peak_memory_gb(device)
    result = {
        "latency_ms": {k: 1e3 * v for k, v in latency.items()},
        "decowam_over_fastwam_latency": latency["decowam"] / latency["fastwam"] - 1.0,
        f"batch{args.batch}_seconds": throughput,
        f"batch{args.batch}_throughput_over_loop": throughput["decowam_loop"] / throughput["decowam_batched"],
        "peak_memory_gb": memory,
    }
    return result  # the models go with this frame; `main` frees their memory


def training_step(args: argparse.Namespace, stage: int) -> dict:
    """Time and peak memory of one optimizer step at the largest of `--train-batches` that fits."""
    device = args.device
    torch.manual_seed(0)
    config = config_for(args, stage)
    policy = build(args, lambda: DecowamPolicy(config)).train()
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-5)
    tried = []
    for batch in sorted(args.train_batches, reverse=True):
        try:
            sample = training_sample(config, batch, device)
            times = []
            reset_peak(device)
            for _ in range(3):  # the first step builds the optimizer state and encodes the prompt
                start = time.perf_counter()
                loss, _ = policy.forward(sample)
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                optimizer.step()
                synchronize(device)
                times.append(time.perf_counter() - start)
            result = {"batch": batch, "step_s": min(times[1:]), "peak_memory_gb": peak_memory_gb(device)}
            break
        except torch.OutOfMemoryError:
            tried.append(batch)
            optimizer.zero_grad(set_to_none=True)
            sample = loss = None
            free(device)
    else:
        result = {"batch": None}
    trainable = sum(p.numel() for p in policy.get_optim_params()) / 1e6
    return {**result, "out_of_memory_at": tried, "trainable_m": trainable, "frames": config.model_video_frames}


def converter(args: argparse.Namespace) -> dict:
    command = [sys.executable, str(ROOT / "benchmarks" / "bench_conversion.py"), "--workers", args.workers,
               "--episodes", str(args.converter_episodes), "--seconds", "10", "--long-minutes", "0"]  # fmt: skip
    out = subprocess.run(command, capture_output=True, text=True, check=True, cwd=ROOT)
    return json.loads(out.stdout[out.stdout.index("{") :])


def markdown(results: dict) -> str:
    lines = [f"# Full-size figures: {results['machine']['device_name']}", "", f"`{results['command']}`", ""]
    for section, body in results["sections"].items():
        lines += [
            f"## {section} ({body['wall_s']:.0f} s)",
            "",
            "```json",
            json.dumps(body["result"], indent=1),
            "```",
            "",
        ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("output", type=Path, help="folder for results.json and results.md")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--device", default="cuda")
    parser.add_argument("--dtype", default="bfloat16")
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--batch", type=int, default=8, help="batch of the throughput measurement")
    parser.add_argument("--train-batches", default="8,4,2,1", help="training batches to try, largest first")
    parser.add_argument("--workers", default="1,2,4,8", help="converter worker counts")
    parser.add_argument("--converter-episodes", type=int, default=8)
    parser.add_argument("--sections", default="inference,compiled_sampler,stage2_training,stage1_training,converter")
    parser.add_argument("--backend", default="inductor", help="torch.compile backend of the compiled_sampler section")
    args = parser.parse_args()
    args.train_batches = [int(b) for b in args.train_batches.split(",")]
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error("--device cuda needs a GPU; try it first with --preset tiny --device cpu --dtype float32.")
    sections = {
        "inference": inference,
        "compiled_sampler": compiled_sampler,
        "stage2_training": lambda a: training_step(a, 2),
        "stage1_training": lambda a: training_step(a, 1),
        "converter": converter,
    }
    chosen = args.sections.split(",")
    unknown = sorted(set(chosen) - set(sections))
    if unknown:
        parser.error(f"--sections: unknown {unknown}; expected some of {list(sections)}.")
    cuda = args.device.startswith("cuda")
    results = {
        "command": " ".join(["python", "benchmarks/gpu_suite.py", *sys.argv[1:]]),
        "machine": {
            "device_name": torch.cuda.get_device_name() if cuda else platform.processor() or platform.machine(),
            "torch": torch.__version__,
            "threads": torch.get_num_threads(),
        },
        "preset": args.preset,
        "dtype": args.dtype,
        "sections": {},
    }
    args.output.mkdir(parents=True, exist_ok=True)
    for name in chosen:
        start = time.perf_counter()
        try:
            result = sections[name](args)
        except Exception as exc:  # one failed section must not lose the others' figures
            result = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc(limit=3)}
        free(args.device)
        results["sections"][name] = {"wall_s": time.perf_counter() - start, "result": result}
        print(f"{name}: {json.dumps(result)}", flush=True)
        (args.output / "results.json").write_text(json.dumps(results, indent=2))
        (args.output / "results.md").write_text(markdown(results))


if __name__ == "__main__":
    main()
