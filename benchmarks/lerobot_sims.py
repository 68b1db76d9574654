"""DECOWAM, ACT and Diffusion Policy on LeRobot's PushT and ALOHA transfer_cube, from the same expert demonstrations.

    python benchmarks/lerobot_sims.py --sim pusht|aloha [--models mean,decowam,act,diffusion] [--demos 50]
        [--episodes 50] [--eval-workers 1] [--eval-chunk N] [--work outputs/bench/SIM] [--smoke]

1. records `--demos` successful expert demonstrations from seed 0 on (`sim.pusht_expert`, the
   push planner; `sim.aloha_expert`, the scripted bimanual expert);
2. trains every model with `lerobot-train` on them (DECOWAM from the dataset's latent cache, whose
   build time counts in its budget), with no dimension flags (widths and channel
   roles come from the dataset) and, like the legged benchmark, replanning every 8 actions, each for
   the steps that fill about the same training time on that simulator (`Sim.options`);
3. evaluates each with `lerobot-eval` on `--episodes` seeds from 1000 on, which no demonstration
   uses, `--eval-workers` models side by side once every model is trained, each in runs of
   `--eval-chunk` episodes kept as they end (an ALOHA episode takes minutes on a CPU);
4. writes each model's row into `benchmarks/results/lerobot_sims_SIM.json` and the simulator's
   section of BENCHMARKS.md from all its rows: success, mean maximum reward, training time, one
   success and one failure video per model and, where the task's reward counts stages (ALOHA), the
   episodes reaching each stage. A model measured in an earlier run keeps its row until it is run
   again, so one model can be added to a table without retraining the others.

A step whose output exists is skipped, so an interrupted run continues where it stopped.
`--smoke` checks the pipeline in minutes: 2 demonstrations, 2 training steps, 1 short episode,
its rows in `--work`/results.json, and BENCHMARKS.md left alone.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import (  # noqa: E402
    CACHED_LAYOUT_ARGS,
    CACHED_LAYOUT_ENV,
    EVAL_BATCH,
    FIGURES_LINK,
    PARALLEL_EVAL_ENV,
    REPO,
    example_videos,
    latent_cache,
    merged_eval_info,
    replace_section,
    run,
)

from lerobot_decowam.evaluation.scripted_policy import scripted_eval_command  # noqa: E402

EVAL_SEED = 1000
LOG_FREQ = 100


@dataclass(frozen=True)
class Sim:
    record: list[str]  # module and options of the expert's recorder, which takes --episodes and --root
    repo_id: str
    eval_args: list[str]  # `lerobot-eval` env options
    smoke_steps: int  # episode length of a smoke evaluation
    # Per model, `lerobot-train` options that replace `MODELS`' options of the same name (or add to them)
    # on this simulator: a step's cost depends on the images (DECOWAM's does not, it trains from
    # latents), so equal training time takes other `--steps`, and larger images may need resizing.
    options: dict[str, tuple[str, ...]] = field(default_factory=dict)
    # Rewards at which the task's reward marks a stage (ALOHA's 1 touched, 2 lifted, 3 touched by the
    # other gripper, 4 transferred), for the table's count of episodes whose maximum reward reached each.
    reward_stages: tuple[float, ...] = ()


SIMS = {
    # The demonstrations' images are 96x96 (gym_pusht's default); LeRobot's pusht env renders 384x384
    # unless told, and the policies must see what they were trained on.
    "pusht": Sim(["lerobot_decowam.sim.pusht_expert"], "local/pusht_expert",
                 ["--env.type=pusht", "--env.observation_height=96", "--env.observation_width=96"], 20,
                 # A Diffusion Policy step at 96x96 takes 0.62 s (27 min); ACT's took 0.94 s in a 40-step probe,
                 # 0.79 s over the whole run (23 min).
                 options={"act": ("--steps=1750",)}),
    "aloha": Sim(["lerobot_decowam.sim.aloha_expert", "--task", "transfer_cube"], "local/aloha_expert_transfer_cube",
                 ["--env.type=aloha", "--env.task=AlohaTransferCube-v0"], 10,
                 # On the 2-core CPU of BENCHMARKS.md an ACT step at 480x640 takes 4.9 s, a DECOWAM step from
                 # its cache 0.079 s (the cache built in 9 min): 29 and 30 min. Diffusion Policy sees each
                 # frame resized to 120x160 and randomly cropped to 108x144, at 0.60 s per step in a 40-step
                 # probe and over the run (3000 steps, 1.2 epochs, 30 min; 1.27 s at 240x320 would leave
                 # 1400 steps, 0.6 epochs).
                 options={"decowam": ("--steps=16000",), "act": ("--steps=350",),
                          "diffusion": ("--steps=3000", "--policy.resize_shape=[120,160]", "--policy.crop_ratio=0.9")},
                 reward_stages=(1, 2, 3, 4)),
}  # fmt: skip
# DECOWAM's policy fields; its latent cache is built with the same ones.
DECOWAM_FIELDS = {"preset": "tiny", "n_action_steps": "8", "optimizer_lr": "3e-4", "action_horizon": "24"}
# The legged benchmark's CPU recipes (see BENCHMARKS.md), each replanning every 8 actions. DECOWAM
# trains from the dataset's latent cache in the legged benchmark's CPU layout (`closed_loop.py`),
# for about Diffusion Policy's training time.
MODELS = {
    "decowam": ["--policy.type=decowam", *(f"--policy.{key}={value}" for key, value in DECOWAM_FIELDS.items()),
                "--batch_size=8", "--steps=12000"],
    "act": ["--policy.type=act", "--policy.pretrained_backbone_weights=null", "--policy.n_action_steps=8",
            "--policy.chunk_size=48", "--policy.optimizer_lr=1e-4", "--policy.optimizer_lr_backbone=1e-4",
            "--batch_size=8", "--steps=2000"],
    "diffusion": ["--policy.type=diffusion", "--policy.pretrained_backbone_weights=null", "--policy.horizon=16",
                  "--policy.n_action_steps=8", "--policy.down_dims=[128,256,512]",
                  "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10", "--batch_size=8",
                  "--steps=2600"],
}  # fmt: skip
SMOKE = {"demos": 2, "steps": 2, "episodes": 1}
RESULTS = REPO / "benchmarks" / "results"  # each simulator's table rows, committed with the figures


def checkpoint(work: Path, name: str) -> Path:
    return work / name / "checkpoints" / "last" / "pretrained_model"


def record(work: Path, sim: Sim, demos: int) -> Path:
    data = work / "data"
    if not (data / "meta" / "info.json").is_file():
        run([sys.executable, "-m", *sim.record, "--episodes", str(demos), "--root", str(data)], work / "record.log")
    return data


def model_args(sim: Sim, name: str, smoke_steps: int | None = None) -> list[str]:
    """`name`'s `lerobot-train` options on `sim`: `MODELS[name]`, each replaced by `sim.options[name]`'s
    option of the same name (the rest of those added), and `--steps` by `smoke_steps` when given."""
    overrides = [*sim.options.get(name, ()), *([f"--steps={smoke_steps}"] if smoke_steps else [])]
    args = {option.split("=", 1)[0]: option for option in MODELS[name]}
    args.update((option.split("=", 1)[0], option) for option in overrides)
    return list(args.values())


def train(work: Path, data: Path, sim: Sim, name: str, smoke_steps: int | None) -> tuple[int, float]:
    """Train `name` (skipped when done) for `smoke_steps` or else its steps on `sim`; returns the steps
    trained and the training time in seconds from LeRobot's step timers, DECOWAM's with its latent
    cache's build time."""
    log, log_freq = work / f"{name}.log", LOG_FREQ if smoke_steps is None else 1
    extra, layout, cache_seconds = [], None, 0.0
    if name == "decowam":
        cache, cache_seconds = latent_cache(work, data, sim.repo_id, DECOWAM_FIELDS)
        extra, layout = [f"--policy.latent_cache={cache}", *CACHED_LAYOUT_ARGS], CACHED_LAYOUT_ENV
    if not checkpoint(work, name).is_dir():
        args = model_args(sim, name, smoke_steps)
        run([sys.executable, "-m", "lerobot.scripts.lerobot_train", f"--dataset.repo_id={sim.repo_id}",
             f"--dataset.root={data}", "--dataset.video_backend=pyav", "--policy.device=cpu",
             "--policy.push_to_hub=false", "--num_workers=1", "--wandb.enable=false", "--save_freq=1000",
             f"--log_freq={log_freq}", *args, *extra, f"--output_dir={work / name}"], log, layout)  # fmt: skip
    steps = json.loads((checkpoint(work, name) / "train_config.json").read_text())["steps"]
    return steps, cache_seconds + step_seconds(log, steps)


def step_seconds(log: Path, steps: int) -> float:
    """`steps` times the median `updt_s + data_s` of the logged intervals: the training time without
    start-up and saving (a run of 350 steps logged every 100 logs 3 intervals, and trains 350 steps)."""
    seconds = []
    for line in log.read_text().replace("\r", "\n").splitlines():
        fields = dict(part.split(":", 1) for part in line.split() if ":" in part)
        if "updt_s" in fields and "data_s" in fields:
            seconds.append(float(fields["updt_s"]) + float(fields["data_s"]))
    return steps * statistics.median(seconds) if seconds else float("nan")


def mean_action_plan(work: Path, data: Path, episodes: int) -> Path:
    """The scripted policy's plan holding the demonstrations' mean action (`meta/stats.json`) for the whole
    of each of `episodes` episodes."""
    mean = json.loads((data / "meta" / "stats.json").read_text())["action"]["mean"]
    plan = work / "mean_action_plan.json"
    plan.write_text(json.dumps([[mean]] * episodes))
    return plan


@dataclass(frozen=True)
class Baseline:
    """A baseline that needs no training, played by the scripted policy through `lerobot-eval`."""

    row: str  # its name in the table
    plan: Callable[[Path, Path, int], Path]  # (work, data, episodes) -> the scripted policy's plan file


BASELINES = {"mean": Baseline("always the mean action", mean_action_plan)}


def evaluate(work: Path, data: Path, sim: Sim, name: str, episodes: int, smoke: bool, chunk: int,
             env: dict | None = None) -> dict:  # fmt: skip
    """`name`'s `lerobot-eval` on `episodes` seeds from `EVAL_SEED`, as runs of `chunk` episodes each (a
    multiple of `EVAL_BATCH`, so each run's batches are those of one whole run), kept as they finish and
    merged into `{name}_eval/eval_info.json`: an interrupted evaluation loses at most one run. A baseline
    (`BASELINES`) is played by the scripted policy, a model from its checkpoint."""
    out = work / f"{name}_eval"
    info = out / "eval_info.json"
    if not info.is_file():
        parts = []
        for first in range(0, episodes, chunk):
            part = out / f"episodes_{first:04d}"
            if not (part / "eval_info.json").is_file():
                shutil.rmtree(part, ignore_errors=True)  # an interrupted run's partial output
                length = [f"--env.episode_length={sim.smoke_steps}"] if smoke else []
                eval_args = [*sim.eval_args, *length, f"--eval.n_episodes={min(chunk, episodes - first)}",
                             f"--eval.batch_size={EVAL_BATCH}",
                             # LeRobot's asynchronous envs start their workers by forkserver, in which the gym
                             # package was never imported, so `gym_pusht/...` is not registered there.
                             "--eval.use_async_envs=false", f"--seed={EVAL_SEED + first}"]  # fmt: skip
                if name in BASELINES:
                    command = scripted_eval_command(part, *eval_args, plan=BASELINES[name].plan(work, data, chunk))
                else:
                    command = [sys.executable, "-m", "lerobot.scripts.lerobot_eval",
                               f"--policy.path={checkpoint(work, name)}", "--policy.device=cpu", *eval_args,
                               f"--output_dir={part}"]  # fmt: skip
                run(command, work / f"{name}_eval_{first:04d}.log", env)
            parts.append(json.loads((part / "eval_info.json").read_text()))
        info.write_text(json.dumps(merged_eval_info(parts), indent=2))
    return json.loads(info.read_text())


def stage_counts(info: dict, stages: tuple[float, ...]) -> list[int]:
    """For each stage reward, how many of an evaluation's episodes reached it at their maximum."""
    max_rewards = [r for task in info["per_task"] for r in task["metrics"]["max_rewards"]]
    return [sum(r >= stage for r in max_rewards) for stage in stages]


def results_table(sim: Sim, results: dict[str, dict]) -> list[str]:
    """BENCHMARKS.md's table of `results` (model -> row), one line per model."""
    stages = "/".join(f"{stage:g}" for stage in sim.reward_stages)
    head = "| model | steps | training time (min) | episodes | success (%) | mean max reward |"
    rule = "|---|---:|---:|---:|---:|---:|"
    if sim.reward_stages:
        head, rule = head + f" episodes reaching reward {stages} |", rule + "---:|"
    lines = [head + " videos |", rule + "---|"]
    # The baselines first, then the models in the order they were measured.
    for name, row in sorted(results.items(), key=lambda item: item[0] not in BASELINES):
        links = ", ".join(f"[{kind}]({FIGURES_LINK}/{video})" for kind, video in sorted(row["videos"].items()))
        trained = row["steps"] is not None
        cells = [BASELINES[name].row if name in BASELINES else name, row["steps"] if trained else "",
                 f"{row['train_s'] / 60:.0f}" if trained else "", row["n_episodes"], f"{row['pc_success']:.0f}",
                 f"{row['avg_max_reward']:.3f}"]  # fmt: skip
        if sim.reward_stages:
            cells.append("/".join(map(str, row["stage_counts"])))
        lines.append("| " + " | ".join(map(str, [*cells, links])) + " |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sim", choices=tuple(SIMS), required=True)
    every_model = ",".join([*BASELINES, *MODELS])
    parser.add_argument("--models", default=every_model, help=f"comma-separated, of {every_model} (the default)")
    parser.add_argument("--demos", type=int, default=50, help="expert demonstrations to record")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes per model")
    parser.add_argument("--eval-workers", type=int, default=1, metavar="N", help="models evaluated side by side")
    parser.add_argument(
        "--eval-chunk", type=int, default=None, metavar="N",
        help=f"episodes per lerobot-eval run (a multiple of {EVAL_BATCH}), each kept as it ends; default: all at once",
    )  # fmt: skip
    parser.add_argument("--work", type=Path, default=None, help="default: outputs/bench/<sim>")
    parser.add_argument("--smoke", action="store_true", help="a minutes-long check of the whole pipeline")
    args = parser.parse_args()
    sim = SIMS[args.sim]
    names = args.models.split(",")
    if unknown := sorted(set(names) - set(MODELS) - set(BASELINES)):
        parser.error(f"unknown models {unknown}; expected some of {[*BASELINES, *MODELS]}")
    if args.eval_workers < 1:
        parser.error(f"--eval-workers must be at least 1, got {args.eval_workers}.")
    if args.eval_chunk is not None and (args.eval_chunk < 1 or args.eval_chunk % EVAL_BATCH):
        parser.error(f"--eval-chunk must be a positive multiple of the batch size {EVAL_BATCH}, got {args.eval_chunk}.")
    args.work = args.work or REPO / "outputs" / "bench" / (f"{args.sim}_smoke" if args.smoke else args.sim)
    args.work.mkdir(parents=True, exist_ok=True)
    demos, episodes = (SMOKE["demos"], SMOKE["episodes"]) if args.smoke else (args.demos, args.episodes)
    data = record(args.work, sim, demos)
    saved = args.work / "results.json" if args.smoke else RESULTS / f"lerobot_sims_{args.sim}.json"
    saved.parent.mkdir(exist_ok=True)
    results: dict[str, dict] = json.loads(saved.read_text()) if saved.is_file() else {}
    trained = {name: train(args.work, data, sim, name, SMOKE["steps"] if args.smoke else None)
               for name in names if name not in BASELINES}  # fmt: skip
    env = PARALLEL_EVAL_ENV if args.eval_workers > 1 else None
    with ThreadPoolExecutor(max_workers=args.eval_workers) as pool:
        chunk = args.eval_chunk or episodes
        jobs = {name: pool.submit(evaluate, args.work, data, sim, name, episodes, args.smoke, chunk, env)
                for name in names}  # fmt: skip
        for name, job in jobs.items():
            info = job.result()
            overall = info["overall"]
            steps, train_s = trained.get(name, (None, 0.0))
            # A smoke run publishes no videos into the figures BENCHMARKS.md links.
            videos = {} if args.smoke else example_videos(args.work, name, args.sim)
            results[name] = {"steps": steps, "train_s": train_s,
                             "pc_success": overall["pc_success"], "avg_max_reward": overall["avg_max_reward"],
                             "n_episodes": overall["n_episodes"], "stage_counts": stage_counts(info, sim.reward_stages),
                             "videos": {kind: path.name for kind, path in videos.items()}}  # fmt: skip
            saved.write_text(json.dumps(results, indent=1) + "\n")
    table = results_table(sim, results)
    if args.smoke:
        print("\n".join(table))
        return
    replace_section(REPO / "BENCHMARKS.md", f"<!-- lerobot-sims:{args.sim}:begin -->",
                    f"<!-- lerobot-sims:{args.sim}:end -->", ["", *table, ""])  # fmt: skip
    print("\n".join(table))


if __name__ == "__main__":
    main()
