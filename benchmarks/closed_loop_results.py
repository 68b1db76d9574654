"""What the closed-loop benchmark reports: training budgets, learning curves, tables and figures."""

from __future__ import annotations

import json
import re
import statistics
import sys
from pathlib import Path

from closed_loop_models import LOG_FREQ, MODELS, REPO_ID, checkpoint, logs_an_interval, start_step, trained
from common import FIGURES, FIGURES_LINK, REPO, example_videos, publish, replace_section, run

EXPERT = "privileged expert"


def cache_seconds(work: Path, name: str) -> float:
    """What `name` was trained from costs once: the latent cache's build time if it used the
    cache, and the VAE's fit time if it used the work folder's fitted VAE; else 0."""
    config = checkpoint(work, name) / "train_config.json"
    if not config.is_file():
        return 0.0
    policy = json.loads(config.read_text())["policy"]
    seconds = 0.0
    if policy.get("latent_cache") and (saved := work / "latent_cache.json").is_file():
        seconds += float(json.loads(saved.read_text())["seconds"])
    if policy.get("vae_model_id") == str(work / "tiny_vae"):
        seconds += float(json.loads((work / "tiny_vae" / "fit_vae.json").read_text())["seconds"])
    return seconds


LOG_FIELD = re.compile(r"(\w+):(-?[\d.]+(?:e[-+]?\d+)?)")


def logged_intervals(work: Path, name: str) -> list[tuple[int, dict[str, float]]]:
    """(step, fields) of every interval `lerobot-train` logged for `name`.

    LeRobot prints steps rounded (`step:1K`), so a line's step is counted from the log frequency,
    after the Stage-1 steps a resumed or Stage-2 model starts from.
    """
    name = trained(name)
    step = start_step(work, name)
    intervals = []
    for line in (work / f"{name}.log").read_text().replace("\r", "\n").splitlines():
        if logs_an_interval(line):
            fields = dict(LOG_FIELD.findall(line))
            step += LOG_FREQ
            intervals.append((step, {key: float(value) for key, value in fields.items() if key != "step"}))
    return intervals


def logged_losses(work: Path, name: str) -> dict[str, list[tuple[int, float]]]:
    """Every loss term `lerobot-train` logged for `name`, as (step, value) pairs."""
    losses: dict[str, list[tuple[int, float]]] = {}
    for step, fields in logged_intervals(work, name):
        for key, value in fields.items():
            if key.startswith(("loss", "q_", "ba_")) or key.endswith("_loss"):  # DECOWAM's terms, ACT's
                losses.setdefault(key, []).append((step, value))
    return losses


def step_seconds(work: Path, name: str) -> float:
    """Training time from LeRobot's own step timers: the steps times the median `updt_s + data_s`.

    Unlike the wall time it leaves out start-up, checkpoint saving, and intervals slowed by other
    work on the machine; a resumed run adds the time of the run it continues and a Stage-2 run
    that of its backbone, so every model's figure is its whole training budget.
    """
    name = trained(name)
    if "averages" in MODELS[name]:
        return step_seconds(work, MODELS[name]["averages"])
    intervals = logged_intervals(work, name)
    median = statistics.median(f["updt_s"] + f["data_s"] for _, f in intervals)
    before = MODELS[name].get("resume_from") or MODELS[name].get("backbone")
    return LOG_FREQ * len(intervals) * median + (step_seconds(work, before) if before else cache_seconds(work, name))


EXECUTED = 8  # the actions every model executes of a chunk before it replans (`n_action_steps`)
REPLAY_SAMPLES = 32
CURVE_POINTS = 25  # at most this many checkpoints of a run are replayed for its curve


def curve_checkpoints(saved: list[Path], limit: int = CURVE_POINTS) -> list[Path]:
    """Of the checkpoint folders `saved` (named by their step, oldest first), those of every k-th
    saving interval, k the smallest that keeps at most `limit`, and always the last: a long run's
    curve keeps its shape at a bounded replay cost, and runs of one saving interval share their steps."""
    if len(saved) <= limit:
        return saved
    interval = min(int(b.name) - int(a.name) for a, b in zip(saved, saved[1:], strict=False))
    every = interval * -(-int(saved[-1].name) // (interval * (limit - 1)))
    return [folder for folder in saved[:-1] if int(folder.name) % every == 0] + saved[-1:]


START_CHANNELS = ("base_vx", "base_vy", "base_wz")  # the table's start-gain column, in this order


def replay_curve(work: Path, data: Path, name: str) -> dict[str, list]:
    """Held-out replay A-MSE of the saved checkpoints of `name` (`curve_checkpoints`), against total training steps.

    `a_mse` scores the whole predicted chunk (48 actions for DECOWAM and ACT at the recipe, 8 for Diffusion
    Policy, which returns only those it executes), `a_mse_executed` the first `EXECUTED` actions,
    which every model predicts and executes; both with the mean-action baseline of the same
    steps. A Stage-2 model counts its backbone's steps too, so every model shares one step axis.
    """
    import torch
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_decowam.evaluation.protocol import split_episodes
    from lerobot_decowam.evaluation.replay import (
        DEFAULT_SEED,
        factor_channels,
        load_policy,
        load_replay_dataset,
        predict_samples,
        replay_samples,
        score,
    )

    saved = curve_checkpoints(sorted(p for p in (work / trained(name) / "checkpoints").glob("[0-9]*") if p.is_dir()))
    config = PreTrainedConfig.from_pretrained(saved[-1] / "pretrained_model")
    dataset = load_replay_dataset(data, REPO_ID, config)
    episodes, _ = split_episodes(data, "val")
    # The same samples for every model: those whose 48-action chunk is mostly recorded.
    indices = replay_samples(dataset, episodes, REPLAY_SAMPLES, horizon=48)
    offset = start_step(work, name) if "backbone" in MODELS[trained(name)] else 0
    curve: dict[str, list] = {key: [] for key in ("steps", "a_mse", "a_mse_mean_action", "a_mse_executed",
                                                  "a_mse_executed_mean_action")}  # fmt: skip
    for folder in saved:
        policy, preprocessor, postprocessor = load_policy(folder / "pretrained_model", device="cpu")
        for key, value in MODELS[name].get("policy", {}).items():
            setattr(policy.config, key, value)
        torch.manual_seed(DEFAULT_SEED)
        replayed = predict_samples(policy, preprocessor, dataset, indices, 4, False, postprocessor, dataset.meta.stats)
        whole, _ = score(replayed, factor_channels(policy.config))
        executed, _ = score(replayed, {}, horizon=EXECUTED)
        curve["steps"].append(offset + int(folder.name))
        curve["a_mse"].append(whole.a_mse)
        curve["a_mse_mean_action"].append(whole.a_mse_mean_action)
        curve["a_mse_executed"].append(executed.a_mse)
        curve["a_mse_executed_mean_action"].append(executed.a_mse_mean_action)
    return curve


def start_gains(work: Path, data: Path, name: str) -> dict[str, float]:
    """Per base channel, how far the final checkpoint's first commands follow the recorded ones.

    `decowam-start-commands` over the training demonstrations' first frames, where only the cameras
    tell the episodes apart (gain 1: it follows them in full, 0: the same command everywhere), over
    the first `EXECUTED` actions, which every model predicts.
    """
    steps = json.loads((checkpoint(work, name) / "train_config.json").read_text())["steps"]
    out = work / f"{name}_start" / str(steps)
    record = out / "start_commands.json"
    if not record.is_file():
        command = [sys.executable, "-m", "lerobot_decowam.cli.start_commands", "--dataset-root", str(data),
                   "--repo-id", REPO_ID, "--split", "train", "--checkpoint", f"{name}={checkpoint(work, name)}",
                   "--steps", str(EXECUTED), "--output", str(out), "--device", "cpu"]  # fmt: skip
        run(command, work / f"{name}_start.log")
    return {fit["channel"]: fit["gain"] for fit in json.loads(record.read_text())["fits"][name]}


def learning_curves(work: Path, data: Path, name: str, curves: dict) -> dict:
    """`name`'s replay curve and logged losses, continuing the run it starts from (`curves`)."""
    curve = replay_curve(work, data, name)
    spec = MODELS[trained(name)]
    losses = {} if "averages" in spec else logged_losses(work, name)
    start = spec.get("backbone") or spec.get("resume_from") or spec.get("averages")
    if start is not None:
        # Its first points are where it starts: the backbone (Stage 2's paths start as the identity)
        # or the resumed run, whose folder holds its checkpoints and whose log holds only its own
        # steps; a weight average's one point follows the whole curve of the run it averages.
        if start not in curves:  # a checkpoint copied into this folder and not evaluated here
            curves[start] = learning_curves(work, data, start, curves)
        before = curves[start]
        if "backbone" in spec:
            cut = sum(1 for step in before["steps"] if step <= start_step(work, name))
        else:
            cut = len(before["steps"]) if "averages" in spec else 0
        curve = {key: before[key][:cut] + values for key, values in curve.items()}
        if "resume_from" in spec:
            losses = {key: before["losses"].get(key, []) + pairs for key, pairs in losses.items()}
        elif "averages" in spec:
            losses = before["losses"]
    return {**curve, "losses": losses}


def plot_curves(work: Path, name: str, curve: dict) -> None:
    """`<name>_curves.png`: held-out replay against steps above, each logged loss term below."""
    from lerobot_decowam.evaluation.plots import plot_learning_curves

    losses = curve["losses"]
    plot_learning_curves(
        curve["steps"],
        {
            "held-out A-MSE, whole chunk": curve["a_mse"],
            "mean action, whole chunk": curve["a_mse_mean_action"],
            f"held-out A-MSE, first {EXECUTED} actions": curve["a_mse_executed"],
            f"mean action, first {EXECUTED} actions": curve["a_mse_executed_mean_action"],
        },
        {key: [value for _, value in pairs] for key, pairs in losses.items()},
        work / f"{name}_curves.png",
        smooth=1,
        loss_steps={key: [step for step, _ in pairs] for key, pairs in losses.items()},
    )


def run_label(task: str, demonstrations: str) -> tuple[str, str]:
    """(BENCHMARKS.md section, figure prefix) of a run; a clean run's are the task's and its variant's."""
    from lerobot_decowam.sim.legged.env_config import TASKS

    if demonstrations == "clean":
        return task, TASKS[task]
    return f"{task}:{demonstrations}", f"{TASKS[task]}_{demonstrations}"


def markers(section: str) -> tuple[str, str]:
    """The comments around `section`'s part of BENCHMARKS.md: a task, or a task and its demonstrations."""
    return f"<!-- closed-loop:{section}:begin -->", f"<!-- closed-loop:{section}:end -->"


def results_table(work: Path, names: list[str], curves: dict, prefix: str) -> list[str]:
    """One markdown table: every model's budget, held-out replay and closed-loop stages, and its videos."""
    from lerobot_decowam.sim.legged.progress import STAGES

    rates = json.loads((work / "stage_progress.json").read_text())
    measures = work / "measures.json"  # from the env's episode records, where the evaluations wrote them
    completion = json.loads(measures.read_text())["table_vii_a"] if measures.is_file() else {}
    first = curves[names[0]]
    lines = [
        f"| model | steps | training time (min) | held-out A-MSE | A-MSE, first {EXECUTED} actions | "
        + " | ".join(f"{stage} (%)" for stage in STAGES) + " | mean completion time (s) | "
        + f"start gain, first {EXECUTED} actions ({', '.join(START_CHANNELS)}) | videos |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(STAGES) + "---:|---:|---|",
        f"| always the mean action | | | {first['a_mse_mean_action'][-1]:.3f} | "
        f"{first['a_mse_executed_mean_action'][-1]:.3f} |" + " |" * len(STAGES) + " | 0 | |",
    ]  # fmt: skip
    if EXPERT in rates["rates"]:  # the ceiling: it reads the true state
        seconds = completion.get(EXPERT, {}).get("completion_time_s")
        lines.append(f"| {EXPERT} | | | | | " + " | ".join(f"{rates['rates'][EXPERT][s]:.0f}" for s in STAGES)
                     + f" | {'' if seconds is None else f'{seconds:.1f}'} | 1 | |")  # fmt: skip
    for name in names:
        curve, row = curves[name], rates["rates"][name]
        videos = example_videos(work, name, prefix)
        links = ", ".join(f"[{kind}]({FIGURES_LINK}/{path.name})" for kind, path in sorted(videos.items()))
        whole = f"{curve['a_mse'][-1]:.3f}" + ("" if curve["a_mse_mean_action"][-1] == first["a_mse_mean_action"][-1]
                                               else f" ({curve['a_mse_mean_action'][-1]:.3f})")  # fmt: skip
        seconds = completion.get(name, {}).get("completion_time_s")
        start = curve.get("start_gains", {})
        gains = ", ".join(f"{start[c]:.2f}" if c in start else "-" for c in START_CHANNELS) if start else ""
        lines.append(
            f"| {name} | {curve['steps'][-1]} | {step_seconds(work, name) / 60:.0f} | {whole} | "
            f"{curve['a_mse_executed'][-1]:.3f} | "
            + " | ".join(f"{row[s]:.0f}" for s in STAGES)
            + f" | {'' if seconds is None else f'{seconds:.1f}'} | {gains} | {links} |"
        )
    return lines


def update_benchmarks_md(work: Path, names: list[str], curves: dict, task: str, demonstrations: str) -> list[str]:
    """Replace the closed-loop section of `task` and `demonstrations` in BENCHMARKS.md with the tables,
    plots and videos of `names`.

    Figures are named after the task's variant and the demonstrations (`short_act_failure.mp4`,
    `near_recovery_decowam_stage1_success.mp4`), so runs never overwrite each other's. Returns the table.
    """
    section, prefix = run_label(task, demonstrations)
    FIGURES.mkdir(exist_ok=True)
    table = results_table(work, names, curves, prefix)
    lines = ["", *table, ""]
    measures = work / "measures.json"
    if measures.is_file():  # Table VII(b) from the env's episode records, with the perturbed evaluations
        from lerobot_decowam.sim.legged.robustness import (
            approach_lines,
            carry_lines,
            closure_lines,
            reach_lines,
            table_b_lines,
        )

        tables = json.loads(measures.read_text())
        lines += [*table_b_lines(tables["table_vii_b"], tables["episodes"]), ""]
        starts = approach_lines(tables.get("approach_by_start", {}))
        if starts:
            lines += ["By where the cube started across the table from the base (episodes / approach % / success %):",
                      "", *starts, ""]  # fmt: skip
        closed = closure_lines(tables.get("first_closure", {}))
        if closed:
            lines += ["First closure of the gripper (its centre seen from the cube; medians):", "", *closed, ""]
        made_up = reach_lines(tables.get("reach", {}))
        if made_up:
            lines += ["Docking error made up by the arm at the first closure (100: all of it, 0: none):", "",
                      *made_up, ""]  # fmt: skip
        carried = carry_lines(tables.get("carry", {}))
        if carried:
            lines += ["After the grasp:", "", *carried, ""]
    progress = publish(work / "stage_progress.png", f"{prefix}_stage_progress.png")
    lines += [f"![stage progress]({FIGURES_LINK}/{progress.name})", ""]
    if (work / "reach.png").is_file():
        reach = publish(work / "reach.png", f"{prefix}_reach.png")
        lines += [f"![first closure against docking pose]({FIGURES_LINK}/{reach.name})", ""]
    shown: set[str] = set()  # a sampling variant replays its model's checkpoint: the same curves, shown once
    for name in names:
        curve = work / f"{name}_curves.png"
        if curve.is_file() and (published := publish(curve, f"{prefix}_{curve.name}")).name not in shown:
            shown.add(published.name)
            lines.append(f"![{name} learning curves]({FIGURES_LINK}/{published.name})")
    lines.append("")
    replace_section(REPO / "BENCHMARKS.md", *markers(section), lines)
    return table
