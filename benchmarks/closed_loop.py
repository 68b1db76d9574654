"""The closed-loop benchmark on the simulated legged manipulator (`make bench`; hours on a 2-core CPU).

    python benchmarks/closed_loop.py [--models decowam,act,diffusion] [--work outputs/bench] [--episodes 50]

1. records expert demonstrations of `PickPlaceShort-v0` (training seeds 100-179, held-out
   replay seeds 200-203) and converts them with the ARMDOG converter;
2. trains every model with `lerobot-train` (`MODELS`: DECOWAM Stage 1 for N steps, Stage 1 resumed
   to N+M steps as the control for the extra training, Stage 2 from the N-step checkpoint for M
   steps; LeRobot's ACT and Diffusion Policy without ImageNet weights);
3. evaluates each with `lerobot-eval` on `--episodes` seeds from 1000 on, which no demonstration
   uses, and replays the DECOWAM checkpoints on the held-out split;
4. writes `closed_loop.md` / `.json` (success and cumulative stage progress per model, training
   wall time) and `stage_progress.png` into `--work`.

A step whose output already exists is skipped, so an interrupted run continues where it stopped,
and `--models decowam` runs one family alone (about two hours).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
REPO_ID = "local/armdog_sim_bench"
TRAIN_SEEDS = (100, 80)  # first seed, count
VAL_SEEDS = (200, 4)
EVAL_SEED = 1000
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}

# The CPU recipe (see BENCHMARKS.md): each camera at 64x64, replanning every 8 actions (0.53 s).
DECOWAM = [
    "--policy.type=decowam", "--policy.preset=tiny", "--policy.image_size=[64,128]",
    "--policy.n_action_steps=8", "--policy.optimizer_lr=3e-4", "--batch_size=8",
]  # fmt: skip
STAGE1_STEPS, STAGE2_STEPS = 3000, 1000
MODELS = {
    "decowam_stage1": {"family": "decowam", "args": [*DECOWAM, f"--steps={STAGE1_STEPS}"]},
    "decowam_stage1_control": {
        "family": "decowam", "resume_from": "decowam_stage1", "steps": STAGE1_STEPS + STAGE2_STEPS,
    },
    "decowam_stage2": {
        "family": "decowam",
        "args": [*DECOWAM, "--policy.stage=2", f"--steps={STAGE2_STEPS}"],
        "backbone": "decowam_stage1",
    },
    "act": {
        "family": "act",
        "args": ["--policy.type=act", "--policy.pretrained_backbone_weights=null", "--policy.n_action_steps=8",
                 "--policy.chunk_size=48", "--batch_size=8", "--steps=3000"],
    },
    "diffusion": {
        "family": "diffusion",
        "args": ["--policy.type=diffusion", "--policy.pretrained_backbone_weights=null", "--batch_size=8",
                 "--steps=3000"],
    },
}  # fmt: skip


def run(command: list[str], log: Path) -> None:
    """Run `command` with its output in `log`; stop the benchmark with the log's tail if it fails."""
    print("$", " ".join(command), flush=True)
    with log.open("w") as handle:
        result = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT, env=ENV, cwd=REPO)
    if result.returncode != 0:
        sys.exit(f"{command[2] if len(command) > 2 else command[0]} failed; see {log}:\n{log.read_text()[-3000:]}")


def record(work: Path) -> Path:
    data = work / "data"
    if (data / "meta" / "info.json").is_file():
        return data
    raw = work / "raw"
    python = [sys.executable, "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(raw), "--variant", "short"]
    run([*python, "--episodes", str(TRAIN_SEEDS[1]), "--seed", str(TRAIN_SEEDS[0])], work / "record_train.log")
    run([*python, "--episodes", str(VAL_SEEDS[1]), "--seed", str(VAL_SEEDS[0]), "--task-folder", "sim_val"],
        work / "record_val.log")  # fmt: skip
    splits = work / "splits.yaml"
    splits.write_text('train: ["sim_pick_place_short"]\nval: ["sim_val"]\n')
    run([sys.executable, "converters/armdog_to_lerobot.py", "--raw-root", str(raw), "--output-root", str(data),
         "--repo-id", REPO_ID, "--splits", str(splits), "--vcodec", "h264", "--preset", "ultrafast"],
        work / "convert.log")  # fmt: skip
    return data


def checkpoint(work: Path, name: str) -> Path:
    return work / name / "checkpoints" / "last" / "pretrained_model"


def train(work: Path, data: Path, name: str) -> float:
    """Train model `name` (skipped if its checkpoint exists); returns the training wall time in seconds."""
    spec, out = MODELS[name], work / name
    timing = work / f"{name}.train_seconds"
    if checkpoint(work, name).is_dir() and timing.is_file():
        return float(timing.read_text())
    splits = json.loads((data / "meta" / "armdog" / "splits.json").read_text())["splits"]
    episodes = json.dumps(splits["train"]["episode_indices"]).replace(" ", "")
    common = [f"--dataset.repo_id={REPO_ID}", f"--dataset.root={data}", "--dataset.video_backend=pyav",
              f"--dataset.episodes={episodes}", "--policy.device=cpu", "--policy.push_to_hub=false",
              "--num_workers=1", "--wandb.enable=false", f"--log_freq={LOG_FREQ}", "--save_freq=1000"]  # fmt: skip
    train_cli = [sys.executable, "-m", "lerobot.scripts.lerobot_train"]
    started = time.perf_counter()
    if "resume_from" in spec:
        # The control continues the N-step run itself (optimizer state included) to N+M steps.
        source = work / spec["resume_from"]
        if not out.exists():
            shutil.copytree(source, out, symlinks=True)
        config = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        run([*train_cli, f"--config_path={config}", "--resume=true", f"--steps={spec['steps']}",
             f"--output_dir={out}"], work / f"{name}.log")  # fmt: skip
        elapsed = float((work / f"{spec['resume_from']}.train_seconds").read_text())
        elapsed += time.perf_counter() - started
    else:
        extra = [f"--policy.backbone_path={checkpoint(work, spec['backbone'])}"] if "backbone" in spec else []
        run([*train_cli, *common, *spec["args"], *extra, f"--output_dir={out}"], work / f"{name}.log")
        elapsed = time.perf_counter() - started
    timing.write_text(f"{elapsed:.0f}")
    return elapsed


def evaluate(work: Path, name: str, episodes: int) -> Path:
    out = work / f"{name}_eval"
    info = out / "eval_info.json"
    if info.is_file():
        return info
    run([sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint(work, name)}",
         "--env.type=armdog_sim", "--env.task=PickPlaceShort-v0", f"--eval.n_episodes={episodes}",
         "--eval.batch_size=2", f"--seed={EVAL_SEED}", "--policy.device=cpu", f"--output_dir={out}"],
        work / f"{name}_eval.log")  # fmt: skip
    return info


LOG_FIELD = re.compile(r"(\w+):(-?[\d.]+(?:e[-+]?\d+)?)")


LOG_FREQ = 100


def logged_intervals(work: Path, name: str) -> list[tuple[int, dict[str, float]]]:
    """(step, fields) of every interval `lerobot-train` logged for `name`.

    LeRobot prints steps rounded (`step:1K`), so a line's step is counted from the log frequency,
    after the Stage-1 steps a resumed or Stage-2 model starts from.
    """
    spec = MODELS[name]
    step = STAGE1_STEPS if "resume_from" in spec or "backbone" in spec else 0
    intervals = []
    for line in (work / f"{name}.log").read_text().replace("\r", "\n").splitlines():
        fields = dict(LOG_FIELD.findall(line))
        if "updt_s" in fields and "loss" in fields:
            step += LOG_FREQ
            intervals.append((step, {key: float(value) for key, value in fields.items() if key != "step"}))
    return intervals


def logged_losses(work: Path, name: str) -> dict[str, list[tuple[int, float]]]:
    """Every loss term `lerobot-train` logged for `name`, as (step, value) pairs."""
    losses: dict[str, list[tuple[int, float]]] = {}
    for step, fields in logged_intervals(work, name):
        for key, value in fields.items():
            if key.startswith(("loss", "q_", "ba_")):
                losses.setdefault(key, []).append((step, value))
    return losses


def step_seconds(work: Path, name: str) -> float:
    """Training time from LeRobot's own step timers: the steps times the median `updt_s + data_s`.

    Unlike the wall time it leaves out start-up, checkpoint saving, and intervals slowed by other
    work on the machine; a resumed run adds the time of the run it continues.
    """
    intervals = logged_intervals(work, name)
    median = statistics.median(f["updt_s"] + f["data_s"] for _, f in intervals)
    resumed = MODELS[name].get("resume_from")
    return LOG_FREQ * len(intervals) * median + (step_seconds(work, resumed) if resumed else 0.0)


def replay_curve(work: Path, data: Path, name: str) -> tuple[list[int], list[float], float]:
    """(total training steps, held-out replay A-MSE, mean-action A-MSE) of every saved checkpoint of `name`.

    A Stage-2 model counts its backbone's steps too, so every model shares one step axis.
    """
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_decowam.evaluation.protocol import split_episodes
    from lerobot_decowam.evaluation.replay import load_replay_dataset, replay, replay_samples

    saved = sorted(p for p in (work / name / "checkpoints").glob("[0-9]*") if p.is_dir())
    config = PreTrainedConfig.from_pretrained(saved[-1] / "pretrained_model")
    dataset = load_replay_dataset(data, REPO_ID, config)
    episodes, _ = split_episodes(data, "val")
    indices = replay_samples(dataset, episodes, 32, horizon=config.action_horizon)
    offset = STAGE1_STEPS if "backbone" in MODELS[name] else 0
    steps, a_mse, mean_action = [], [], 0.0
    for folder in saved:
        result, _ = replay(folder / "pretrained_model", dataset, indices, with_video=False, device="cpu")
        steps.append(offset + int(folder.name))
        a_mse.append(result.a_mse)
        mean_action = result.a_mse_mean_action
    return steps, a_mse, mean_action


def learning_curves(work: Path, data: Path, name: str, curves: dict) -> dict:
    """`name`'s replay curve and logged losses as a plot, continuing the run it starts from (`curves`)."""
    from lerobot_decowam.evaluation.plots import plot_learning_curves

    steps, a_mse, mean_action = replay_curve(work, data, name)
    losses = logged_losses(work, name)
    start = MODELS[name].get("backbone") or MODELS[name].get("resume_from")
    if start is not None:
        # Its first point is where it starts: the backbone (Stage 2's paths start as the identity) or
        # the resumed run; a resumed run's log holds only its own steps.
        before = curves[start]
        cut = sum(1 for step in before["steps"] if step <= STAGE1_STEPS) if "backbone" in MODELS[name] else 0
        steps, a_mse = before["steps"][:cut] + steps, before["a_mse"][:cut] + a_mse
        if "resume_from" in MODELS[name]:
            losses = {key: before["losses"].get(key, []) + pairs for key, pairs in losses.items()}
    plot_learning_curves(
        steps,
        {"held-out A-MSE": a_mse, "mean action": [mean_action] * len(steps)},
        {key: [value for _, value in pairs] for key, pairs in losses.items()},
        work / f"{name}_curves.png",
        smooth=1,
        loss_steps={key: [step for step, _ in pairs] for key, pairs in losses.items()},
    )
    return {"steps": steps, "a_mse": a_mse, "a_mse_mean_action": mean_action, "losses": losses}


FIGURES = REPO / "benchmarks" / "figures"
BEGIN, END = "<!-- closed-loop:begin -->", "<!-- closed-loop:end -->"


def example_videos(work: Path, name: str) -> dict[str, Path]:
    """The first rendered success and failure of `name`'s evaluation, copied into `FIGURES`."""
    info = json.loads((work / f"{name}_eval" / "eval_info.json").read_text())
    picked = {}
    for task in info["per_task"]:
        metrics = task["metrics"]
        # lerobot-eval renders the first episodes, in order.
        for video, success in zip(metrics.get("video_paths", []), metrics["successes"], strict=False):
            kind = "success" if success else "failure"
            if kind in picked:
                continue
            target = FIGURES / f"{name}_{kind}.mp4"
            shutil.copyfile(video, target)
            picked[kind] = target
    return picked


def update_benchmarks_md(work: Path, names: list[str], seconds: dict[str, float]) -> None:
    """Replace the closed-loop section of BENCHMARKS.md with this run's tables, plots and videos."""
    FIGURES.mkdir(exist_ok=True)
    lines = [BEGIN, "", (work / "stage_progress.md").read_text().strip(), ""]
    lines += ["| model | training time (min) | wall time (min) | videos |", "|---|---:|---:|---|"]
    for name in names:
        videos = example_videos(work, name)
        links = ", ".join(f"[{kind}](figures/{path.name})" for kind, path in sorted(videos.items()))
        lines.append(f"| {name} | {step_seconds(work, name) / 60:.0f} | {seconds[name] / 60:.0f} | {links} |")
    shutil.copyfile(work / "stage_progress.png", FIGURES / "stage_progress.png")
    lines += ["", "![stage progress](figures/stage_progress.png)", ""]
    for name in names:
        curves = work / f"{name}_curves.png"
        if curves.is_file():
            shutil.copyfile(curves, FIGURES / curves.name)
            lines.append(f"![{name} learning curves](figures/{curves.name})")
    lines += ["", END]
    text = (REPO / "BENCHMARKS.md").read_text()
    if BEGIN in text:
        head, _, rest = text.partition(BEGIN)
        text = head + "\n".join(lines) + rest.partition(END)[2]
    else:
        text = text.rstrip() + "\n\n" + "\n".join(lines) + "\n"
    (REPO / "BENCHMARKS.md").write_text(text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", default="decowam,act,diffusion", help="comma-separated model families")
    parser.add_argument("--work", type=Path, default=REPO / "outputs" / "bench")
    parser.add_argument("--episodes", type=int, default=50, help="closed-loop episodes per model")
    args = parser.parse_args()
    families = set(args.models.split(","))
    names = [name for name, spec in MODELS.items() if spec["family"] in families]
    if not names:
        parser.error(f"--models must name some of {sorted({s['family'] for s in MODELS.values()})}")
    args.work.mkdir(parents=True, exist_ok=True)
    data = record(args.work)
    seconds = {name: train(args.work, data, name) for name in names}
    curves: dict[str, dict] = {}
    for name in names:  # MODELS lists every run after the one it starts from
        if MODELS[name]["family"] == "decowam":
            curves[name] = learning_curves(args.work, data, name, curves)
    (args.work / "learning_curves.json").write_text(json.dumps(curves, indent=1))
    evals = {name: evaluate(args.work, name, args.episodes) for name in names}
    progress = [sys.executable, "-m", "lerobot_decowam.sim.legged.progress", "--output", str(args.work)]
    run([*progress, *(f"--eval={name}={path}" for name, path in evals.items())], args.work / "progress.log")
    (args.work / "train_seconds.json").write_text(json.dumps(seconds, indent=1))
    update_benchmarks_md(args.work, names, seconds)
    print((args.work / "stage_progress.md").read_text())


if __name__ == "__main__":
    main()
