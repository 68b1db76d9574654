"""Record expert demonstrations of the simulated legged manipulator as raw ARMDOG episodes.

    python -m lerobot_decowam.sim.legged.record --raw-root DIR --episodes N --seed S \\
        [--camera-size HxW] [--task-folder NAME] [--variant transport|short|near] [--camera-hz 15|30] [--depth]
        [--command-noise arm=RAD,base=M_PER_S,correlation_s=S]
        [--perturbation kind=cube,stage=grasp,delay_s=S,distance=M [--perturbation ...] --perturbed-fraction F]
        [--native-rates [arm_hz=200,gripper_hz=100,base_hz=50,camera_hz=30,base_command_hz=5,jitter_s=0.001]]
        [--dock-error ahead=M,side=M,yaw=RAD,fraction=F] [--no-pauses] [--reach-within M]

Episode i uses seed S + i and is written to `<raw-root>/<task-folder>/seed_<S+i>.hdf5`. The
control rate is 30 Hz: twice the 15 Hz the converter resamples to and the policy acts at, so
the dataset's grid lands on control steps and a policy step is exactly two control steps.

`--command-noise` executes each expert command plus seeded correlated noise and records the
clean one (`command_noise`): demonstrations that show the way back from small errors.
`--perturbation` applies one of `lerobot-eval`'s seeded perturbations (`perturbation`) to a
seeded `--perturbed-fraction` of the episodes, and the expert, which replans from the true state,
recovers: with `kind=cube,stage=grasp` the cube is taken from the gripper after the lift and the
recording shows a lost grasp followed by a new one. Given several times, each perturbed episode
gets one of them, a seeded choice (`chosen_perturbation`). `--dock-error` has the expert dock at a
seeded offset from its docking pose in a seeded share of the episodes and grasp from there
(`dock_error`): demonstrations of the arm making up for the base. These options' episodes may
fail; the exit status then stays 0 and the summary counts the successes.

`--no-pauses` records the expert without its still segments (`expert.Expert`'s `pauses`): a
policy that sees one frame cannot tell how long a pause has lasted, so it cannot tell when to end it.
`--reach-within M` has the arm start its descent when the base is M metres from its docking pose,
while the base finishes docking (`expert.Expert`'s `reach_within`): whole-body motion in place of
a hover while the base creeps the last centimetres.

`--native-rates` samples every stream at the robot's own rate with clock jitter (`native_rates`)
and holds base commands between their updates; each episode's summary reports how far the
converter's aligned state and action lie from the simulator's true ones (`alignment`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .command_noise import CommandNoise
from .dock_error import DockError
from .errors import SimOptionError
from .layout import VARIANTS
from .native_rates import NativeRates, TrueState
from .perturbation import PerturbationOptions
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


def parse_options(text: str, options: type, flag: str) -> object:
    """'name=value,...' -> the dataclass `options` with those fields set; numbers where the default is one."""
    fields = {f.name: f for f in dataclasses.fields(options)}
    values: dict[str, object] = {}
    for item in filter(None, text.split(",")):
        name, _, value = (part.strip() for part in item.partition("="))
        if name not in fields:
            raise argparse.ArgumentTypeError(f"{flag} takes {sorted(fields)}, got {name!r} in {text!r}.")
        if isinstance(fields[name].default, float):
            try:
                values[name] = float(value)
            except ValueError:
                raise argparse.ArgumentTypeError(f"{flag} {name} must be a number, got {value!r}.") from None
        else:
            values[name] = value
    try:
        return options(**values)
    except (ValueError, SimOptionError) as error:
        raise argparse.ArgumentTypeError(f"{flag}: {error}") from None


def add_options_flag(
    parser: argparse.ArgumentParser, flag: str, options: type, summary: str, bare: bool = False, repeat: bool = False
) -> None:
    """`flag name=value,...` parsed into the dataclass `options` (None when absent); with `bare`, the
    flag alone gives the defaults; with `repeat`, the flag may be given several times (a list)."""
    extra = {"nargs": "?", "const": options()} if bare else {}
    if repeat:
        extra["action"] = "append"
    parser.add_argument(flag, type=lambda text: parse_options(text, options, flag), default=None, help=summary, **extra)


def perturbed(seed: int, fraction: float) -> bool:
    """Whether the episode of `seed` is perturbed: a seeded draw, the same for every run."""
    return bool(np.random.default_rng([seed, 0xFA]).random() < fraction)


def chosen_perturbation(seed: int, perturbations: Sequence[PerturbationOptions]) -> PerturbationOptions:
    """Which of `perturbations` a perturbed episode of `seed` gets: a seeded choice on a stream of its
    own, so that `perturbed` selects the same episodes however many there are."""
    return perturbations[int(np.random.default_rng([seed, 0xFB]).integers(len(perturbations)))]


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
    noise: CommandNoise | None = None,
    perturbations: Sequence[PerturbationOptions] = (),
    perturbed_fraction: float = 1.0,
    rates: NativeRates | None = None,
    dock_error: DockError | None = None,
    pauses: bool = True,
    reach_within: float | None = None,
) -> list[dict]:
    """Record `episodes` expert episodes; one summary per episode (path, seed, success, steps, stages, seconds).

    With `rates` every stream is recorded at its native rate (`native_rates`; `camera_hz` is then
    `rates.camera_hz`) and each summary adds `alignment`: the converter's aligned output against the
    simulator's true state at its grid times (`conversion_check.alignment_errors`).

    `stages` maps each stage of `progress.STAGES` the episode reached to the control step it was reached at,
    and `dock_step` is the step the base docked at (`measures.EpisodeMonitor`), None if it did not.
    One of `perturbations` (`chosen_perturbation`) applies to each episode `perturbed(seed,
    perturbed_fraction)` selects, and its summary names it; `dock_error` applies to those its own
    seeded draw selects, whose summaries give the `dock_offset`. `pauses=False` drops the expert's
    still segments; `reach_within` starts the descent that far from the dock.
    """
    from .conversion_check import alignment_errors
    from .expert import Expert
    from .measures import EpisodeMonitor, MeasureOptions
    from .perturbation import Perturbation
    from .progress import STAGES
    from .rollout import record_rollout
    from .task import CONTROL_HZ, INSTRUCTION, LeggedPickPlace

    if rates is None and CONTROL_HZ % camera_hz:
        raise ValueError(f"--camera-hz must divide the control rate {CONTROL_HZ}, got {camera_hz}.")
    folder = task_folder or f"sim_pick_place_{variant}"
    task = LeggedPickPlace(variant, camera_size=camera_size)
    expert = Expert(task, pauses, reach_within)
    summaries = []
    monitor = EpisodeMonitor(MeasureOptions(), CONTROL_HZ)
    try:
        for i in tqdm(range(episodes), desc="record", unit="episode"):
            started = time.perf_counter()
            episode_seed = seed + i
            process = noise.process(episode_seed) if noise is not None and noise.active else None
            push = bool(perturbations) and perturbed(episode_seed, perturbed_fraction)
            shove = Perturbation(chosen_perturbation(episode_seed, perturbations), CONTROL_HZ) if push else None
            truth = TrueState() if rates is not None else None
            offset = dock_error.offset(episode_seed) if dock_error is not None else None
            log, success = record_rollout(
                task, episode_seed, expert.commands(offset), CONTROL_HZ // camera_hz, depth, monitor, process,
                shove, rates, truth,
            )  # fmt: skip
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
                    "attempts": expert.attempts,
                    "perturbed": shove is not None and shove.steps_applied > 0,
                    "perturbation": None if shove is None else dataclasses.asdict(shove.options),
                    "dock_offset": None if offset is None else [round(float(v), 4) for v in offset],
                    "steps": len(log.samples["command"]["t"]),
                    "stages": {s: k for s, k in zip(STAGES, monitor.stages.first_step, strict=True) if k is not None},
                    "dock_step": monitor.dock_step,
                    "seconds": round(time.perf_counter() - started, 2),
                }
            )
            if truth is not None:
                summaries[-1]["alignment"] = alignment_errors(path, truth)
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
    add_options_flag(
        parser, "--command-noise", CommandNoise, "noise on the executed commands: arm=RAD,base=M_PER_S,correlation_s=S"
    )
    add_options_flag(
        parser,
        "--perturbation",
        PerturbationOptions,
        "a perturbation of lerobot-eval's: kind=cube|base,stage=STAGE,delay_s=S,distance=M,yaw=RAD; "
        "given several times, each perturbed episode gets one of them",
        repeat=True,
    )
    parser.add_argument("--perturbed-fraction", type=float, default=1.0, help="share of episodes perturbed")
    add_options_flag(
        parser,
        "--native-rates",
        NativeRates,
        "record each stream at its own rate, jittered (arm_hz=200,gripper_hz=100,base_hz=50,camera_hz=30,"
        "base_command_hz=5,jitter_s=0.001 by default) and check the converter's alignment against the true state",
        bare=True,
    )
    add_options_flag(
        parser,
        "--dock-error",
        DockError,
        "the expert docks at a seeded offset and grasps from there (ahead=0.02,side=0.03,yaw=0.04,fraction=1 "
        "by default)",
        bare=True,
    )
    parser.add_argument(
        "--no-pauses", dest="pauses", action="store_false", help="the expert without its still segments"
    )
    parser.add_argument(
        "--reach-within", type=float, default=None, metavar="M",
        help="the arm starts its descent when the base is M metres from its docking pose (default: once docked)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be at least 1, got {args.episodes}.")
    if args.reach_within is not None and args.reach_within <= 0:
        parser.error(f"--reach-within is the base's distance to its dock in metres, > 0; got {args.reach_within}.")
    if not 0.0 <= args.perturbed_fraction <= 1.0:
        parser.error(f"--perturbed-fraction must lie in [0, 1], got {args.perturbed_fraction}.")
    summaries = record_episodes(
        args.raw_root,
        args.episodes,
        args.seed,
        args.camera_size,
        args.task_folder,
        args.variant,
        args.camera_hz,
        args.depth,
        args.command_noise,
        args.perturbation or (),
        args.perturbed_fraction,
        args.native_rates,
        args.dock_error,
        args.pauses,
        args.reach_within,
    )
    successes = sum(s["success"] for s in summaries)
    print(json.dumps({"episodes": summaries, "successes": successes}, indent=1))
    noisy = args.command_noise is not None and args.command_noise.active
    off_path = noisy or args.perturbation is not None or args.dock_error is not None
    return 0 if off_path or successes == len(summaries) else 1


if __name__ == "__main__":
    sys.exit(main())
