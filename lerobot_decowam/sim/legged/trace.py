"""Trace one closed-loop episode of a trained policy on the simulated legged manipulator, step by step.

    python -m lerobot_decowam.sim.legged.trace --checkpoint CKPT --seed 1012 --output trace.json \\
        [--every 4] [--env.task=PickPlaceShort-v0 --env.episode_length=300 ...]

The episode is run by `lerobot-eval`'s own rollout, with the checkpoint's processors. At every
policy step the trace keeps the gripper's centre point seen from the cube in the base's frame
(ahead, side, up; m), the gripper's opening (1 open), whether it touches the cube, the stages that hold at that moment
(`LeggedPickPlace.stage_conditions`) and the command executed. It writes them as JSON and prints
every `--every`-th step: where an episode stalls (a hover never descended, a closed gripper
never lifted, a base that creeps) reads off the rows.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .env_config import ArmdogSimEnv
from .measures import in_base_frame
from .progress import STAGES


def trace_episode(checkpoint: str, env_cfg: ArmdogSimEnv, seed: int) -> list[dict]:
    """The rows of one episode from `seed`: at each policy step, the state the command was chosen in and the command."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.factory import make_env, make_env_pre_post_processors
    from lerobot.policies.factory import make_policy, make_pre_post_processors
    from lerobot.scripts.lerobot_eval import rollout
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # as LeRobot's commands do: DECOWAM's policy type, among others
    policy_cfg = PreTrainedConfig.from_pretrained(checkpoint)
    policy_cfg.pretrained_path = checkpoint
    policy_cfg.device = "cpu"
    policy = make_policy(cfg=policy_cfg, env_cfg=env_cfg)
    policy.eval()
    on_cpu = {"device_processor": {"device": "cpu"}}
    preprocessor, postprocessor = make_pre_post_processors(
        policy_cfg=policy_cfg, pretrained_path=checkpoint, preprocessor_overrides=on_cpu
    )
    env_pre, env_post = make_env_pre_post_processors(env_cfg=env_cfg, policy_cfg=policy_cfg)
    env = next(iter(next(iter(make_env(env_cfg, n_envs=1).values())).values()))
    rows: list[dict] = []

    def observe(vector_env) -> None:
        task = vector_env.envs[0].unwrapped.sim_task
        base, cube = task.base_pose_xy_yaw(), task.cube_pose()[:3]
        rows.append(
            {
                "t": task.time,
                "tcp_from_cube": list(in_base_frame(base, task.tcp_position() - cube)),
                "cube_z": float(cube[2]),
                "opening": task.gripper_opening(),
                "touching": task.touches_cube(),
                "stages": [stage for stage, holds in zip(STAGES, task.stage_conditions(), strict=True) if holds],
            }
        )

    try:
        with torch.no_grad():
            result = rollout(env, policy, env_pre, env_post, preprocessor, postprocessor, seeds=[seed],
                             render_callback=observe)  # fmt: skip
    finally:
        env.close()
    commands = result["action"][0].tolist()
    # The env resets itself after the last step, so the rows past the last command are a new episode's.
    rows = rows[: len(commands)]
    for row, command in zip(rows, commands, strict=True):
        row["command"] = command
    return rows


def table(rows: list[dict], every: int) -> str:
    lines = ["  t (s) | gripper from cube: ahead, side, up (mm) | opening | touch | stages | gripper, base cmd"]
    for row in rows[::every]:
        offset = ", ".join(f"{1000 * v:5.0f}" for v in row["tcp_from_cube"])
        command = row["command"]
        commands = f"{command[6]:5.2f}, " + " ".join(f"{v:5.2f}" for v in command[7:10])
        stages = ",".join(row["stages"]) or "-"
        touching = int(row["touching"])
        lines.append(f"{row['t']:7.2f} | {offset:>39} | {row['opening']:7.2f} | {touching:5d} | {stages} | {commands}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    import draccus

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", required=True, help="a pretrained_model folder")
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--output", type=Path, required=True, help="the trace's JSON file")
    parser.add_argument("--every", type=int, default=4, help="print every N-th policy step")
    args, rest = parser.parse_known_args(argv)
    unknown = [item for item in rest if not item.startswith("--env.")]
    if unknown:
        parser.error(f"unknown arguments {unknown}; env options are given as --env.NAME=VALUE.")
    if not (Path(args.checkpoint) / "config.json").is_file():
        print(f"trace: {args.checkpoint} has no config.json; expected a pretrained_model folder.", file=sys.stderr)
        return 2
    try:
        env_cfg = draccus.parse(ArmdogSimEnv, args=[f"--{item[len('--env.') :]}" for item in rest])
    except (draccus.utils.ParsingError, draccus.utils.DecodingError) as exc:
        print(f"trace: {exc}", file=sys.stderr)
        return 2
    rows = trace_episode(args.checkpoint, env_cfg, args.seed)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps({"checkpoint": args.checkpoint, "seed": args.seed, "rows": rows}))
    print(table(rows, max(1, args.every)))
    print(f"Wrote {len(rows)} steps to {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
