"""Record expert demonstrations of the simulated legged manipulator as raw ARMDOG episodes.

    python -m lerobot_decowam.sim.legged.record --raw-root DIR --episodes N --seed S \\
        [--camera-size HxW] [--task-folder NAME] [--variant transport|short|near] [--camera-hz 15|30] [--depth]

Episode i uses seed S + i and is written to `<raw-root>/<task-folder>/seed_<S+i>.hdf5`. The
control rate is 30 Hz: twice the 15 Hz the converter resamples to and the policy acts at, so
the dataset's grid lands on control steps and a policy step is exactly two control steps.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from tqdm import tqdm

from .layout import VARIANTS
from .raw_recorder import write_raw_episode

ROBOT_TYPE = "armdog_sim"


def parse_size(text: str) -> tuple[int, int]:
    """'HxW' -> (H, W)."""
    try:
        height, width = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--camera-size must look like 96x128 (HxW), got {text!r}.") from None
    if height < 16 or width < 16:
        raise argparse.ArgumentTypeError(f"--camera-size must be at least 16x16, got {text!r}.")
    return height, width


def episode_path(raw_root: Path, task_folder: str, seed: int) -> Path:
    return raw_root / task_folder / f"seed_{seed:06d}.hdf5"


def record_episodes(
    raw_root: Path,
    episodes: int,
    seed: int,
    camera_size: tuple[int, int] = (96, 128),
    task_folder: str | None = None,
    variant: str = "transport",
    camera_hz: int = 15,
    depth: bool = False,
) -> list[dict]:
    """Record `episodes` expert episodes; one summary per episode (path, seed, success, steps, stages, seconds).

    `stages` maps each stage of `progress.STAGES` the episode reached to the control step it was reached at.
    """
    from .expert import Expert
    from .progress import STAGES, StageTracker
    from .rollout import record_rollout
    from .task import CONTROL_HZ, INSTRUCTION, LeggedPickPlace

    if CONTROL_HZ % camera_hz:
        raise ValueError(f"--camera-hz must divide the control rate {CONTROL_HZ}, got {camera_hz}.")
    folder = task_folder or f"sim_pick_place_{variant}"
    task = LeggedPickPlace(variant, camera_size=camera_size)
    expert = Expert(task)
    summaries = []
    progress = StageTracker()
    try:
        for i in tqdm(range(episodes), desc="record", unit="episode"):
            started = time.perf_counter()
            episode_seed = seed + i
            log, success = record_rollout(
                task, episode_seed, expert.commands(), CONTROL_HZ // camera_hz, depth, progress
            )
            path = write_raw_episode(
                episode_path(raw_root, folder, episode_seed),
                log,
                instruction=INSTRUCTION,
                episode_id=f"{folder}-seed_{episode_seed:06d}",
                success=success,
                robot_type=ROBOT_TYPE,
            )
            summaries.append(
                {
                    "path": str(path),
                    "seed": episode_seed,
                    "success": success,
                    "steps": len(log.samples["command"]["t"]),
                    "stages": {s: k for s, k in zip(STAGES, progress.first_step, strict=True) if k is not None},
                    "seconds": round(time.perf_counter() - started, 2),
                }
            )
    finally:
        task.close()
    return summaries


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--raw-root", type=Path, required=True, help="folder that receives <task-folder>/*.hdf5")
    parser.add_argument("--episodes", type=int, required=True, help="number of episodes")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode; episode i uses seed + i")
    parser.add_argument("--camera-size", type=parse_size, default=(96, 128), help="HxW of both cameras")
    parser.add_argument("--task-folder", default=None, help="default: sim_pick_place_<variant>")
    parser.add_argument("--variant", choices=tuple(VARIANTS), default="transport")
    parser.add_argument("--camera-hz", type=int, choices=(15, 30), default=15, help="camera frame rate")
    parser.add_argument("--depth", action="store_true", help="also record each camera's depth (uint16 mm)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}.")
    summaries = record_episodes(
        args.raw_root,
        args.episodes,
        args.seed,
        args.camera_size,
        args.task_folder,
        args.variant,
        args.camera_hz,
        args.depth,
    )
    successes = sum(s["success"] for s in summaries)
    print(json.dumps({"episodes": summaries, "successes": successes}, indent=1))
    return 0 if successes == len(summaries) else 1


if __name__ == "__main__":
    sys.exit(main())
