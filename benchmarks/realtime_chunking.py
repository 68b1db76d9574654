"""Deployment on the simulated robot: synchronous execution, naive chunk switching and RTC under latency.

    python benchmarks/realtime_chunking.py --checkpoint CKPT [--task PickPlaceNear-v0] [--seeds 10]
        [--latencies measured,1.3] [--time-scale 0.25] [--seconds 20] [--work outputs/bench/rtc] [--workers 1]
        [--guide-beyond-delay N] [--guidance-weight W] [--lerobot-queue] [--rtc-unguided-channels C,C]

Every run is LeRobot's `lerobot-rollout` on `--robot.type=armdog_sim` in real time, one process per
seed (seeds from 1000, which no demonstration uses), with the checkpoint's chunks taking exactly
the latency under test (`--policy.simulated_latency_s`; `measured` is the checkpoint's own median
chunk latency on this computer). The world runs at `--time-scale` (simulated seconds per
wall-clock second) so that simulation, rendering and inference fit a small computer; every
latency below is in simulated seconds, which is what the robot experiences. Modes:

- `sync`: `--inference.type=sync`; the robot holds its last command while each chunk is computed;
- `naive`: `--inference.type=rtc` with the guidance weight at 1e-9: chunks computed ahead while the
  previous one executes, then switched to as they arrive, past the actions the delay consumed;
- `rtc`: the same with LeRobot's real-time chunking guidance toward the unexecuted actions, or, for
  a checkpoint trained with `executed_prefix_max`, with the delayed actions given to it as executed
  (`lerobot_decowam/executed_prefix.py`; `naive` then gives it none).

Both asynchronous modes start the next chunk when `action_horizon - n_action_steps` of the
checkpoint's actions are left (40 of 48: replanning about every 8 actions, as `lerobot-eval` runs
it), or earlier where the latency would otherwise empty the queue first (at most the whole chunk),
and RTC blends over two thirds of the chunk (32 of 48), or with `--guide-beyond-delay N` over the
actions the delay consumes and N more, so that the executed ones follow the new chunk, and with
`--guidance-weight W` holds each chunk to the previous one at most with LeRobot's
`max_guidance_weight` W instead of its 10. Each new chunk skips the actions the robot executed while
it was computed (DECOWAM's rule, `lerobot_decowam/rtc_queue.py`); `--lerobot-queue` measures LeRobot
0.6.1's own, which skips `ceil(latency x fps)` of them, also from the first chunk;
`--rtc-unguided-channels 7,8,9` leaves those action channels unguided by RTC. Writes `results.json`,
`results.md` (success, stage progress, and per episode the largest jump between consecutive commands
of the arm joints and of the base velocity, and the largest kink, the change of that change, which
singles out chunk boundaries from fast smooth motion; means over episodes; and what the episodes
reached: approach, grasp, time to dock, the base's drift while the arm grasps and the gripper's
height above the cube at its first closure) and `commands.png` (commanded trajectories across
boundaries) into `--work`, and the section of BENCHMARKS.md (`--section NAME`: the section between
`<!-- realtime-chunking:NAME:begin/end -->`). Its tables keep the rows of earlier invocations on the
same checkpoint, task and time scale into the same `--work`, whose episodes stay there.
Episodes already recorded in `--work` are not run again. `--latencies 0:sync,1.3` runs only
synchronous execution without delay and every mode at 1.3 s. `--workers 2` runs two seeds' rollouts
side by side, one intra-op thread each: each stays in real time as long as its chunk's compute is
shorter than the latency under test (`--policy.simulated_latency_s` only waits out the rest).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import FIGURES, FIGURES_LINK, replace_section  # noqa: E402

ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}
# Rollouts side by side (`--workers`) take one intra-op thread each, so that neither waits for a core.
PARALLEL_ENV = {**ENV, "OMP_NUM_THREADS": "1"}
FIRST_SEED = 1000
POLICY_HZ = 15
MODES = ("sync", "naive", "rtc")
ARM, BASE = slice(0, 6), slice(7, 10)  # command channels (the record's command rows start with the time)


def markers(section: str) -> tuple[str, str]:
    """BENCHMARKS.md markers of a section; the unnamed one is the first measurement's."""
    name = f"realtime-chunking:{section}" if section else "realtime-chunking"
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def latency_modes(text: str) -> list[tuple[str, list[str]]]:
    """`--latencies` as (latency, its modes): items `LATENCY` (every mode) or `LATENCY:MODE+MODE`,
    a latency in simulated seconds or `measured`; `0:sync,1.3` -> [("0", ["sync"]), ("1.3", MODES)]."""
    out = []
    for item in text.split(","):
        latency, _, modes = item.partition(":")
        chosen = modes.split("+") if modes else list(MODES)
        unknown = [mode for mode in chosen if mode not in MODES]
        if unknown or not latency or (latency != "measured" and not _is_number(latency)):
            raise SystemExit(
                f"--latencies item {item!r} must be LATENCY or LATENCY:MODE+MODE, a latency in seconds or "
                f"`measured` and modes among {', '.join(MODES)}."
            )
        out.append((latency, chosen))
    return out


def _is_number(text: str) -> bool:
    try:
        return float(text) >= 0
    except ValueError:
        return False


@dataclass(frozen=True)
class AsyncOptions:
    """How the asynchronous modes run, where they differ from the defaults: `beyond_delay`, the
    actions past the delay RTC guides (default two thirds of the chunk), `max_weight`, LeRobot's
    `max_guidance_weight` for the `rtc` mode (default its 10), `lerobot_queue`, LeRobot 0.6.1's
    own rule for the actions each new chunk skips (`ceil(latency x fps)`, also from the first chunk)
    instead of DECOWAM's (those the robot executed meanwhile, `lerobot_decowam/rtc_queue.py`), and
    `unguided`, the action channels the `rtc` mode leaves unguided (`rtc_unguided_channels`)."""

    beyond_delay: int | None = None
    max_weight: float | None = None
    lerobot_queue: bool = False
    unguided: tuple[int, ...] = ()

    def suffix(self, mode: str) -> str:
        """The folder suffix of `mode`'s episodes under these options, so that no variant reuses another's."""
        beyond = "" if mode == "sync" or self.beyond_delay is None else f"_beyond{self.beyond_delay}"
        weight = "" if mode != "rtc" or self.max_weight is None else f"_weight{self.max_weight:g}"
        queue = "_lerobotqueue" if mode != "sync" and self.lerobot_queue else ""
        unguided = "" if mode != "rtc" or not self.unguided else "_unguided" + "x".join(map(str, self.unguided))
        return beyond + weight + queue + unguided


def mode_flags(checkpoint: Path, mode: str, latency: float = 0.0, options: AsyncOptions = AsyncOptions()) -> list[str]:
    """`lerobot-rollout` flags of `mode` for the checkpoint's chunk (`action_horizon`,
    `n_action_steps`) at `latency` simulated seconds per chunk; RTC guides two thirds of the chunk,
    or with `options.beyond_delay` the actions the delay consumes and that many more."""
    if mode == "sync":
        return ["--inference.type=sync"]
    path = checkpoint / "config.json"
    if not path.is_file():
        raise SystemExit(f"{checkpoint} has no config.json; expected a DECOWAM `pretrained_model` folder.")
    config = json.loads(path.read_text())
    horizon, steps = config["action_horizon"], config["n_action_steps"]
    if not 0 < steps < horizon:
        raise SystemExit(
            f"{checkpoint} executes {steps} of its {horizon} actions per chunk; asynchronous modes need "
            "fewer executed than predicted (`--policy.n_action_steps` below `action_horizon`)."
        )
    # The next chunk arrives `latency` after it is asked for; asked for with fewer actions left, the
    # queue runs dry first and the robot waits, as in synchronous execution.
    delay = math.ceil(latency * POLICY_HZ)
    threshold = min(horizon, max(horizon - steps, delay + 1))
    beyond = options.beyond_delay
    guided = round(2 * horizon / 3) if beyond is None else min(horizon, delay + beyond)
    flags = [
        "--inference.type=rtc",
        f"--inference.queue_threshold={threshold}",
        f"--inference.rtc.execution_horizon={guided}",
        *(["--policy.rtc_skip_executed_only=false"] if options.lerobot_queue else []),
    ]
    if mode == "naive":
        # A checkpoint trained to be given the delayed actions would otherwise be given them.
        given = ["--policy.executed_prefix_max=0"] if config.get("executed_prefix_max", 0) else []
        return [*flags, "--inference.rtc.max_guidance_weight=1e-9", *given]
    weight = [] if options.max_weight is None else [f"--inference.rtc.max_guidance_weight={options.max_weight:g}"]
    unguided = [f"--policy.rtc_unguided_channels=[{','.join(map(str, options.unguided))}]"] if options.unguided else []
    return flags + weight + unguided


def measured_latency(checkpoint: Path) -> float:
    """The checkpoint's median chunk latency (s) on this computer, on a live-style observation."""
    from lerobot_decowam.modeling_decowam import DecowamPolicy

    policy = DecowamPolicy.from_pretrained(checkpoint).eval()
    batch = policy.placeholder_observation()
    times = []
    for _ in range(6):
        start = time.perf_counter()
        policy.predict_action_chunk(batch)
        times.append(time.perf_counter() - start)
    return statistics.median(times[1:])


def rollout(checkpoint: Path, args: argparse.Namespace, mode: str, latency: float, seed: int, out: Path) -> dict:
    """One `lerobot-rollout` episode; returns the robot's record."""
    record = out / f"seed_{seed:06d}.json"
    if not record.is_file():
        scale = args.time_scale
        command = [
            str(Path(sys.executable).with_name("lerobot-rollout")), f"--policy.path={checkpoint}", "--device=cpu",
            f"--policy.simulated_latency_s={latency / scale}", "--robot.type=armdog_sim", f"--robot.task={args.task}",
            f"--robot.seed={seed}", f"--robot.time_scale={scale}", f"--robot.episode_records={out}",
            f"--fps={POLICY_HZ * scale}", f"--duration={args.seconds / scale}", "--play_sounds=false",
            "--return_to_initial_position=false", "--task=pick up the red cube and put it on the green disk",
            *mode_flags(checkpoint, mode, latency, args.options),
        ]  # fmt: skip
        out.mkdir(parents=True, exist_ok=True)
        with (out / f"seed_{seed:06d}.log").open("w") as log:
            env = PARALLEL_ENV if args.workers > 1 else ENV
            result = subprocess.run(command, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=REPO)
        if result.returncode != 0:
            sys.exit(f"lerobot-rollout failed; see {out / f'seed_{seed:06d}.log'}")
    return json.loads(record.read_text())


def rollouts(checkpoint: Path, args: argparse.Namespace, mode: str, latency: float, out: Path) -> list[dict]:
    """The records of `--seeds` episodes from `FIRST_SEED`, in seed order, `--workers` at a time."""
    seeds = range(FIRST_SEED, FIRST_SEED + args.seeds)
    with ThreadPoolExecutor(max_workers=args.workers) as pool:
        return list(pool.map(functools.partial(rollout, checkpoint, args, mode, latency, out=out), seeds))


def _largest(differences: np.ndarray, channels: slice) -> float:
    return float(np.abs(differences[:, channels]).max()) if len(differences) else 0.0


def episode_measures(record: dict) -> dict:
    """Success, stage progress and the largest command jumps of one episode.

    A jump is the change between consecutive commands; a kink the change of that change (the
    second difference), which fast but smooth motion keeps small and a switch to a chunk that
    does not continue the last one makes about as large as the jump itself.
    """
    commands = np.asarray(record["commands"])[:, 1:]
    first, second = np.diff(commands, n=1, axis=0), np.diff(commands, n=2, axis=0)
    reached = sum(time is not None for time in record["stage_times_s"].values())
    return {
        "success": bool(record["success"]),
        "progress": reached / len(record["stage_times_s"]),
        "arm_jump": _largest(first, ARM),
        "base_jump": _largest(first, BASE),
        "arm_kink": _largest(second, ARM),
        "base_kink": _largest(second, BASE),
        "commands_per_s": len(commands) / max(record["simulated_s"], 1e-9),
        **episode_reach(record),
    }


def episode_reach(record: dict) -> dict:
    """What one episode reached: whether it approached and grasped, when it docked (the approach
    stage's time, s), how far the base moved while the arm grasped (m, where it docked: the drift
    measure's grasp phase) and how high above the cube's center the gripper first closed (m)."""
    times = record["stage_times_s"]
    drift = (record.get("drift") or {}).get("grasp") if record.get("docked") else None
    closure = record.get("first_closure_tcp_from_cube")
    return {
        "approached": times.get("approach") is not None,
        "grasped": times.get("grasp") is not None,
        "dock_s": times.get("approach"),
        "grasp_drift_m": None if not drift else float(drift[0]),
        "closure_height_m": None if not closure else float(closure[2]),
    }


def _median_of(values: list[float | None]) -> float | None:
    present = [value for value in values if value is not None]
    return statistics.median(present) if present else None


def summarize(episodes: list[dict]) -> dict:
    return {
        "episodes": len(episodes),
        "success": 100.0 * statistics.mean(e["success"] for e in episodes),
        "progress": 100.0 * statistics.mean(e["progress"] for e in episodes),
        "arm_jump": statistics.mean(e["arm_jump"] for e in episodes),
        "base_jump": statistics.mean(e["base_jump"] for e in episodes),
        "arm_kink": statistics.mean(e["arm_kink"] for e in episodes),
        "base_kink": statistics.mean(e["base_kink"] for e in episodes),
        "commands_per_s": statistics.mean(e["commands_per_s"] for e in episodes),
        "approached": sum(e["approached"] for e in episodes),
        "grasped": sum(e["grasped"] for e in episodes),
        "successes": sum(e["success"] for e in episodes),
        "dock_s": _median_of([e["dock_s"] for e in episodes]),
        "grasp_drift_m": _median_of([e["grasp_drift_m"] for e in episodes]),
        "closure_height_m": _median_of([e["closure_height_m"] for e in episodes]),
    }


def mode_folder(work: Path, mode: str, latency_key: str, options: AsyncOptions = AsyncOptions()) -> Path:
    """Where the episodes of `mode` at `latency_key` (`0.65`) go under `options`."""
    return work / f"{mode}_{latency_key}{options.suffix(mode)}"


def plot(work: Path, latency_key: str, seed: int, options: AsyncOptions = AsyncOptions()) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for mode in MODES:
        path = mode_folder(work, mode, latency_key, options) / f"seed_{seed:06d}.json"
        if not path.is_file():
            continue  # a mode not run at this latency
        record = json.loads(path.read_text())
        commands = np.asarray(record["commands"])
        label = mode + options.suffix(mode)
        axes[0].step(commands[:, 0], commands[:, 1 + 1], where="post", label=label)
        axes[1].step(commands[:, 0], commands[:, 1 + 7], where="post", label=label)
    axes[0].set_ylabel("arm joint 1 target (rad)")
    axes[1].set_ylabel("base vx command (m/s)")
    axes[1].set_xlabel("simulated time (s)")
    axes[0].legend()
    axes[0].set_title(f"Commands at {latency_key} s of chunk latency, seed {seed}")
    figure.tight_layout()
    path = work / "commands.png"
    figure.savefig(path, dpi=110)
    return path


def _optional(value: float | None, digits: int) -> str:
    return "" if value is None else f"{value:.{digits}f}"


# Each table's columns after latency and mode: (header, the cell of a row of `summarize`).
COMMAND_COLUMNS = [
    ("episodes", lambda row: f"{row['episodes']}"),
    ("success (%)", lambda row: f"{row['success']:.0f}"),
    ("stage progress (%)", lambda row: f"{row['progress']:.0f}"),
    ("largest arm jump (rad)", lambda row: f"{row['arm_jump']:.3f}"),
    ("largest arm kink (rad)", lambda row: f"{row['arm_kink']:.3f}"),
    ("largest base jump", lambda row: f"{row['base_jump']:.3f}"),
    ("largest base kink", lambda row: f"{row['base_kink']:.3f}"),
    ("commands per s", lambda row: f"{row['commands_per_s']:.1f}"),
]
# What the episodes of each row reached: counts, and medians over the episodes that have them.
REACH_COLUMNS = [
    ("approach", lambda row: f"{row['approached']}"),
    ("grasp", lambda row: f"{row['grasped']}"),
    ("success", lambda row: f"{row['successes']}"),
    ("median time to dock (s)", lambda row: _optional(row["dock_s"], 1)),
    ("median base drift while grasping (m)", lambda row: _optional(row["grasp_drift_m"], 3)),
    ("median closure height (m)", lambda row: _optional(row["closure_height_m"], 3)),
]


def table(results: dict, columns: list = COMMAND_COLUMNS) -> list[str]:
    """A markdown table of `results` ({latency: {mode: row}}), one line per row, in `columns`."""
    lines = [
        "| chunk latency (s) | mode | " + " | ".join(header for header, _ in columns) + " |",
        "|---:|---|" + "---:|" * len(columns),
    ]
    for key, modes in results.items():
        for mode, row in modes.items():
            lines.append(f"| {key} | {mode} | " + " | ".join(cell(row) for _, cell in columns) + " |")
    return lines


def _channels(text: str) -> tuple[int, ...]:
    """`7,8,9` as channel indices, for `--rtc-unguided-channels`."""
    try:
        return tuple(int(item) for item in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected action channels such as 7,8,9, got {text!r}") from None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="a DECOWAM `pretrained_model` folder")
    parser.add_argument("--task", default="PickPlaceNear-v0")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument(
        "--latencies", default="measured,1.3", help="simulated seconds per chunk or `measured`, each with `:MODE+MODE`"
    )
    parser.add_argument("--time-scale", type=float, default=0.25)
    parser.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per episode")
    parser.add_argument("--work", type=Path, default=REPO / "outputs" / "bench" / "rtc")
    parser.add_argument("--no-benchmarks-md", action="store_true", help="leave BENCHMARKS.md as it is")
    parser.add_argument("--section", default="", help="name of the BENCHMARKS.md section to write (default: the first)")
    parser.add_argument("--workers", type=int, default=1, help="rollouts side by side, one intra-op thread each")
    parser.add_argument(
        "--guide-beyond-delay", type=int, default=None, metavar="N",
        help="RTC guides the actions the delay consumes and N more (default: two thirds of the chunk)",
    )  # fmt: skip
    parser.add_argument(
        "--guidance-weight", type=float, default=None, metavar="W",
        help="RTC's `max_guidance_weight`, how hard a chunk is held to the previous one (default: LeRobot's 10)",
    )  # fmt: skip
    parser.add_argument(
        "--lerobot-queue", action="store_true",
        help="LeRobot's own rule for the actions each new chunk skips (ceil(latency x fps)) instead of DECOWAM's",
    )  # fmt: skip
    parser.add_argument(
        "--rtc-unguided-channels", type=_channels, default=(), metavar="C,C",
        help="action channels RTC leaves to the policy, e.g. 7,8,9 (ARMDOG's base velocity)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.workers < 1:
        parser.error(f"--workers must be at least 1, got {args.workers}.")
    if args.guidance_weight is not None and args.guidance_weight <= 0:
        parser.error(f"--guidance-weight must be positive, got {args.guidance_weight}.")
    args.options = AsyncOptions(
        args.guide_beyond_delay, args.guidance_weight, args.lerobot_queue, args.rtc_unguided_channels
    )
    args.work.mkdir(parents=True, exist_ok=True)
    plan = latency_modes(args.latencies)
    for _, modes in plan:  # a checkpoint that cannot run a planned mode stops here, before any rollout
        for mode in modes:
            mode_flags(args.checkpoint, mode)
    results: dict[str, dict] = {}
    latencies = []
    for key, modes in plan:
        latency = measured_latency(args.checkpoint) if key == "measured" else float(key)
        latencies.append(latency)
        label = f"{latency:.2f}" + (" (measured)" if key == "measured" else "")
        results.setdefault(label, {})
        for mode in modes:
            out = mode_folder(args.work, mode, f"{latency:.2f}", args.options)
            episodes = [episode_measures(record) for record in rollouts(args.checkpoint, args, mode, latency, out)]
            name = mode + args.options.suffix(mode)  # `rtc_weight1`: the table names a variant's rows
            results[label][name] = summarize(episodes)
            print(label, name, json.dumps(results[label][name]), flush=True)
    figure = plot(args.work, f"{max(latencies):.2f}", FIRST_SEED, args.options)
    run = {"checkpoint": str(args.checkpoint.resolve()), "task": args.task, "time_scale": args.time_scale}
    merged = with_earlier_rows(args.work, {**run, "results": results})
    (args.work / "results.json").write_text(json.dumps(merged, indent=1))
    lines = [*table(merged["results"]), "", *table(merged["results"], REACH_COLUMNS)]
    (args.work / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if not args.no_benchmarks_md:
        update_benchmarks_md(lines, figure, args.section)


def with_earlier_rows(work: Path, run: dict) -> dict:
    """`run` (its `checkpoint`, `task`, `time_scale` and `results` by latency and mode) with the rows that
    earlier invocations on the same checkpoint, task and time scale left in `work`'s `results.json`, this
    run's rows replacing theirs: the tables then hold every row whose episodes the folder keeps."""
    path = work / "results.json"
    earlier = json.loads(path.read_text()) if path.is_file() else None
    if earlier is None or any(earlier.get(key) != run[key] for key in ("checkpoint", "task", "time_scale")):
        if earlier is not None:
            print(f"{path} holds another checkpoint's, task's or time scale's rows: they are replaced.", flush=True)
        return run
    results = {label: dict(rows) for label, rows in earlier["results"].items()}
    for label, rows in run["results"].items():
        results.setdefault(label, {}).update(rows)
    return {**run, "results": results}


def update_benchmarks_md(lines: list[str], figure: Path, section: str) -> None:
    name = f"rtc_commands_{section}.png" if section else "rtc_commands.png"
    shutil.copyfile(figure, FIGURES / name)
    block = ["", *lines, "", f"![commands across chunk boundaries]({FIGURES_LINK}/{name})", ""]
    replace_section(REPO / "BENCHMARKS.md", *markers(section), block)


if __name__ == "__main__":
    main()
