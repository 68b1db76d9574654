"""The privileged expert evaluated like a policy: the ceiling row of the closed-loop tables.

    python -m lerobot_decowam.sim.legged.expert_eval --output DIR [--episodes 50] [--seed 1000] \\
        [--env.task=PickPlaceShort-v0] [--env.perturbation.kind=base] [any other --env.* option]

Runs the expert (which reads the true state and replans, `expert`) in the same gymnasium env
`lerobot-eval` steps, at the 15 Hz policy rate (each command held for two control steps), on
seeds `--seed` + i, with the `--env.*` options of `lerobot-eval --env.type=armdog_sim`. It
writes the env's episode records into `DIR/episodes` and an `eval_info.json` of
`lerobot-eval`'s shape, so `progress --eval expert=DIR/eval_info.json` puts it beside the models.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .env_config import POLICY_HZ, TASKS, ArmdogSimEnv
from .expert import Expert
from .gym_env import LeggedPickPlaceEnv
from .task import CONTROL_HZ


def at_policy_rate(commands: Iterator[np.ndarray], substeps: int) -> Iterator[np.ndarray]:
    """One command per policy step; the expert still advances every control step (its plan counts them)."""
    for command in commands:
        yield command
        for _ in range(substeps - 1):
            if next(commands, None) is None:
                return


def run_episode(env: LeggedPickPlaceEnv, seed: int, episode_length: int) -> tuple[list[float], bool]:
    """Rewards of one expert episode on `env` and whether it succeeded."""
    env.reset(seed=seed)
    commands = at_policy_rate(Expert(env.sim_task).commands(), CONTROL_HZ // POLICY_HZ)
    rewards, command, success = [], None, False
    for _ in range(episode_length):
        command = next(commands, command)  # after the script ends, hold its last command
        _, reward, success, _, _ = env.step(command)
        rewards.append(float(reward))
        if success:
            break
    return rewards, bool(success)


def evaluate(cfg: ArmdogSimEnv, episodes: int, seed: int, output: Path) -> dict:
    """Run the expert on seeds `seed` + i; write and return the `eval_info.json`."""
    # The expert never looks at the cameras: they are not rendered.
    kwargs = {**cfg.gym_kwargs, "episode_records": str(output / "episodes"), "render_cameras": False}
    episode_length = kwargs.pop("max_episode_steps")
    env = LeggedPickPlaceEnv(TASKS[cfg.task], **kwargs)
    sums, maxima, successes = [], [], []
    try:
        for i in tqdm(range(episodes), desc="expert", unit="episode"):
            rewards, success = run_episode(env, seed + i, episode_length)
            sums.append(sum(rewards))
            maxima.append(max(rewards))
            successes.append(success)
    finally:
        env.close()
    metrics = {"sum_rewards": sums, "max_rewards": maxima, "successes": successes, "video_paths": []}
    overall = {"pc_success": 100.0 * float(np.mean(successes)), "n_episodes": episodes, "video_paths": []}
    info = {"per_task": [{"task_group": "armdog_sim", "task_id": 0, "metrics": metrics}], "overall": overall}
    output.mkdir(parents=True, exist_ok=True)
    (output / "eval_info.json").write_text(json.dumps(info, indent=2))
    return info


def main(argv: list[str] | None = None) -> int:
    import draccus

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=Path, required=True, help="folder for eval_info.json and episodes/")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=1000, help="seed of episode 0, as lerobot-eval's --seed")
    args, rest = parser.parse_known_args(argv)
    unknown = [item for item in rest if not item.startswith("--env.")]
    if unknown:
        parser.error(f"unknown arguments {unknown}; env options are given as --env.NAME=VALUE.")
    env_args = [f"--{item[len('--env.') :]}" for item in rest]
    try:
        cfg = draccus.parse(ArmdogSimEnv, args=env_args)
    except (draccus.utils.ParsingError, draccus.utils.DecodingError) as exc:
        print(f"expert_eval: {exc}", file=sys.stderr)
        return 2
    info = evaluate(cfg, args.episodes, args.seed, args.output)
    print(json.dumps(info["overall"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
