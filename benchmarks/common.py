"""Shared benchmark helpers: interleaved timing, device sync, suite configs, logged commands, BENCHMARKS.md sections."""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Everything runs offline; MuJoCo renders headless.
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
# The CPU layout of a DECOWAM run from its latent cache (BENCHMARKS.md, "Training steps per second
# under each CPU layout"): the `tiny` model gains nothing from a second intra-op thread, so the
# update runs on one core and the dataloader worker (`--num_workers=1`) on the other, decoding
# with torchcodec; the frames it decodes go unused, since the cache holds their latents.
CACHED_LAYOUT_ENV = {"OMP_NUM_THREADS": "1"}
CACHED_LAYOUT_ARGS = ["--dataset.video_backend=torchcodec"]
# Evaluations side by side (`--eval-workers`) take one intra-op thread each: two processes that each
# spin two threads on two cores slow each other far more than twice.
PARALLEL_EVAL_ENV = {"OMP_NUM_THREADS": "1"}
EVAL_BATCH = 2  # environments per `lerobot-eval` batch, in every benchmark
FIGURES = REPO / "benchmarks" / "figures"  # plots and videos that BENCHMARKS.md links
FIGURES_LINK = FIGURES.relative_to(REPO).as_posix()  # ... as BENCHMARKS.md, at the root, links them


def interleaved_medians(candidates: dict[str, Callable[[], object]], repeats: int, warmup: int = 2) -> dict[str, float]:
    """Median seconds per call of each candidate, calling them round-robin `repeats` times."""
    for _ in range(warmup):
        for run in candidates.values():
            run()
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, run in candidates.items():
            start = time.perf_counter()
            run()
            samples[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in samples.items()}


def synchronize(device: str) -> None:
    """Wait for a GPU's queued work, so wall-clock timing covers it."""
    if device.startswith("cuda"):
        import torch

        torch.cuda.synchronize()


def suite_config(preset: str, stage: int, device: str, dtype: str, **overrides):
    """A `DecowamConfig` for timing runs: Stage 2 embeds its backbone, and at `paper` the frozen parts are
    of kind `random` (Wan2.2's VAE architecture, UMT5-XXL-wide contexts), so nothing is downloaded."""
    from lerobot_decowam.configuration_decowam import DecowamConfig

    frozen = {"vae_kind": "random", "text_encoder_kind": "random"} if preset == "paper" else {}
    return DecowamConfig(
        preset=preset, stage=stage, backbone_embedded=stage == 2, base_model_id="", device=device,
        torch_dtype=dtype, **frozen, **overrides,
    )  # fmt: skip


def replace_section(markdown: Path, begin: str, end: str, lines: list[str]) -> None:
    """Put `lines` between the markers `begin` and `end` of `markdown`, or append them with the markers."""
    block = "\n".join([begin, *lines, end])
    text = markdown.read_text()
    if begin in text:
        head, _, rest = text.partition(begin)
        text = head + block + rest.partition(end)[2]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    markdown.write_text(text)


def field_option(text: str) -> tuple[str, str]:
    """A `--set FIELD=VALUE` argument as `(field, value)`; the value stays text, as `--set` passes it on."""
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"--set {text!r} must be FIELD=VALUE, e.g. 'image_size=[96,256]'")
    return name, value


# The VAE is frozen in every DECOWAM run, so the latents of each clip are the same in every epoch and
# every run: `decowam-cache-latents` encodes them once per dataset and the DECOWAM runs train from them
# (`--policy.latent_cache`), the same loss at several times the steps per second (BENCHMARKS.md). Its
# build time counts once in the budget of each DECOWAM model trained from it.


def latent_cache(work: Path, data: Path, repo_id: str, fields: dict[str, str]) -> tuple[Path, float]:
    """The latent cache of dataset `data` for DECOWAM runs with policy `fields` and the seconds its
    build took, built once per work folder (`latent_cache.json`); a cache of the same latents already
    in `data` is reused, with the build time it took then."""
    from lerobot_decowam.backbone.latent_cache import build_seconds

    saved = work / "latent_cache.json"
    if not (saved.is_file() and Path(json.loads(saved.read_text())["path"]).is_file()):
        log = work / "latent_cache.log"
        started = time.perf_counter()
        sets = [option for key, value in fields.items() for option in ("--set", f"{key}={value}")]
        run([sys.executable, "-m", "lerobot_decowam.cli.cache_latents", "--dataset-root", str(data),
             "--repo-id", repo_id, *sets], log)  # fmt: skip
        path = log.read_text().strip().rsplit("--policy.latent_cache=", 1)[-1]
        seconds = build_seconds(path)  # that of the build, where the cache existed already
        seconds = round(time.perf_counter() - started) if seconds is None else seconds
        saved.write_text(json.dumps({"path": path, "seconds": seconds}))
    cache = json.loads(saved.read_text())
    return Path(cache["path"]), float(cache["seconds"])


def run(command: list[str], log: Path, env: dict[str, str] | None = None, append: bool = False) -> None:
    """Run `command` from the repository root with its output in `log` (after what it holds, with
    `append`; `env` added to the environment); stop with the log's tail if it fails."""
    print("$", " ".join(command), flush=True)
    with log.open("a" if append else "w") as handle:
        result = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, env={**ENV, **(env or {})}, cwd=REPO)
    if result.returncode != 0:
        sys.exit(f"{command[2] if len(command) > 2 else command[0]} failed; see {log}:\n{log.read_text()[-3000:]}")


def publish(source: Path, name: str) -> Path:
    """`source` copied into `FIGURES` as `name`, unless a byte-identical figure is there already under
    another name (a model's video or curves shown again in a later section): that one is returned."""
    FIGURES.mkdir(exist_ok=True)
    data = source.read_bytes()
    for existing in sorted(FIGURES.glob(f"*{source.suffix}")):
        if existing.name != name and existing.stat().st_size == len(data) and existing.read_bytes() == data:
            return existing
    target = FIGURES / name
    target.write_bytes(data)
    return target


def merged_eval_info(parts: list[dict]) -> dict:
    """The `eval_info.json` of one `lerobot-eval` run over all episodes of `parts`: runs on consecutive
    seeds, in seed order, each with the batch size of the whole. Episode lists are concatenated and
    every average taken over the episodes; the videos are the first part's, since `lerobot-eval`
    renders a run's first episodes and readers pair the i-th video with the i-th episode."""
    episode_lists = ("sum_rewards", "max_rewards", "successes")
    tasks: dict[tuple, dict] = {}
    for index, part in enumerate(parts):
        for task in part["per_task"]:
            key = (task["task_group"], task["task_id"])
            if key not in tasks:
                tasks[key] = {"task_group": key[0], "task_id": key[1],
                              "metrics": {**{name: [] for name in episode_lists}, "video_paths": [],
                                          "predicted_video_paths": []}}  # fmt: skip
            metrics = tasks[key]["metrics"]
            for name in episode_lists:
                metrics[name] += task["metrics"][name]
            if index == 0:
                metrics["video_paths"] = list(task["metrics"].get("video_paths", []))

    def summary(metrics: list[dict]) -> dict:
        episodes = {name: [value for m in metrics for value in m[name]] for name in episode_lists}
        n = len(episodes["successes"])
        return {"avg_sum_reward": sum(episodes["sum_rewards"]) / n, "avg_max_reward": sum(episodes["max_rewards"]) / n,
                "pc_success": 100 * sum(map(float, episodes["successes"])) / n, "n_episodes": n,
                "video_paths": [path for m in metrics for path in m["video_paths"]]}  # fmt: skip

    groups: dict[str, list[dict]] = {}
    for task in tasks.values():
        groups.setdefault(task["task_group"], []).append(task["metrics"])
    overall = summary([task["metrics"] for task in tasks.values()])
    eval_s = sum(part["overall"].get("eval_s", 0.0) for part in parts)
    overall |= {"eval_s": eval_s, "eval_ep_s": eval_s / overall["n_episodes"]}
    return {"per_task": list(tasks.values()), "per_group": {name: summary(m) for name, m in groups.items()},
            "overall": overall}  # fmt: skip


def example_videos(work: Path, name: str, prefix: str) -> dict[str, Path]:
    """The first rendered success and failure of `name`'s evaluation, copied into `FIGURES`; then,
    for a kind still missing, those of `{name}_eval_rendered` (an episode rendered again)."""
    picked = {}
    for folder in (work / f"{name}_eval", work / f"{name}_eval_rendered"):
        if not (folder / "eval_info.json").is_file():
            continue
        for task in json.loads((folder / "eval_info.json").read_text())["per_task"]:
            metrics = task["metrics"]
            # lerobot-eval renders the first episodes, in order.
            for video, success in zip(metrics.get("video_paths", []), metrics["successes"], strict=False):
                kind = "success" if success else "failure"
                if kind in picked:
                    continue
                picked[kind] = publish(Path(video), f"{prefix}_{name}_{kind}.mp4")
    return picked
