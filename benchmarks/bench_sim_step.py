"""What stage-progress tracking adds to an `armdog_sim` env step.

    MUJOCO_GL=egl python benchmarks/bench_sim_step.py --steps 150 --rounds 3

One env, one seed. Per round, the same steps are timed twice, alternating: through
`env.step` (control steps, stage conditions after each, cameras) and through the bare
task (the same control steps and cameras, no stage conditions). The ratio of the two
is the tracking's cost.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=150, help="policy steps per timing")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    from lerobot_decowam.sim.legged.gym_env import LeggedPickPlaceEnv

    env = LeggedPickPlaceEnv("short")
    task, substeps = env._task, env._substeps

    def timed(step) -> float:
        obs, _ = env.reset(seed=args.seed)
        action = obs["agent_pos"].astype(np.float64)
        started = time.perf_counter()
        for _ in range(args.steps):
            step(action)
        return time.perf_counter() - started

    def bare(action: np.ndarray) -> None:
        for _ in range(substeps):
            task.apply(action)
        env._observation()

    tracked, untracked = [], []
    for _ in range(args.rounds):
        tracked.append(timed(env.step))
        untracked.append(timed(bare))
    env.close()
    ratios = [t / u for t, u in zip(tracked, untracked, strict=True)]
    print(json.dumps({
        "steps": args.steps,
        "env_step_ms": round(1000 * statistics.median(tracked) / args.steps, 3),
        "bare_step_ms": round(1000 * statistics.median(untracked) / args.steps, 3),
        "ratio_per_round": [round(r, 3) for r in ratios],
    }, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
