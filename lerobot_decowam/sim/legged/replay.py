"""Replay the commands of a recorded raw episode from the same seed and write what the simulator did.

    python -m lerobot_decowam.sim.legged.replay --raw-file IN --seed S --variant V --out OUT [--steps N]

The camera size and rate are taken from IN. OUT is a raw episode like IN (its `success` is
the simulator's verdict after the replayed commands); when the episode is reproduced, every
stream of OUT equals IN's, or IN's first N commands and N + 1 sensor samples with `--steps`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

from . import interface
from .raw_recorder import write_raw_episode


def read_commands(path: Path) -> tuple[np.ndarray, tuple[int, int], float, float, bool, str, str]:
    """(commands (N, 14), camera (H, W), camera period, command period, has depth, instruction, robot type)."""
    with h5py.File(path, "r") as f:
        cmd = f["command"]
        commands = np.zeros((len(cmd["t"]), interface.DIM), dtype=np.float32)
        commands[:, interface.ARM] = cmd["arm"][()]
        commands[:, interface.GRIPPER] = cmd["gripper"][()]
        commands[:, interface.BASE] = cmd["base_velocity"][()]
        head = f["camera/head"]
        size = tuple(int(v) for v in head["rgb"].shape[1:3])
        camera_period = float(np.median(np.diff(head["t"][()])))
        command_period = float(np.median(np.diff(cmd["t"][()])))
        depth = "depth" in head
        return commands, size, camera_period, command_period, depth, f.attrs["instruction"], f.attrs["robot_type"]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--raw-file", type=Path, required=True)
    parser.add_argument("--seed", type=int, required=True, help="the seed the episode was recorded with")
    parser.add_argument("--variant", choices=("transport", "short"), required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--steps", type=int, default=None, help="replay only the first STEPS commands")
    args = parser.parse_args(argv)
    if args.steps is not None and args.steps < 1:
        parser.error(f"--steps must be at least 1, got {args.steps}.")

    from .rollout import record_rollout
    from .task import LeggedPickPlace

    commands, size, camera_period, command_period, depth, instruction, robot_type = read_commands(args.raw_file)
    commands = commands[: args.steps]
    task = LeggedPickPlace(args.variant, camera_size=size)
    try:
        log, success = record_rollout(task, args.seed, commands, round(camera_period / command_period), depth)
    finally:
        task.close()
    write_raw_episode(
        args.out, log, instruction=instruction, episode_id=args.out.stem, success=success, robot_type=robot_type
    )
    print(json.dumps({"out": str(args.out), "success": success, "steps": len(commands)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
