"""`--policy.type=scripted`, a LeRobot policy that plays given actions, and `lerobot-eval` run with it.

It checks simulator evaluations (an expert's actions replayed must succeed, a held pose must not)
and plays baselines that need no training, such as a dataset's mean action held for a whole episode.
It is registered only in the process `scripted_eval_command` starts.
"""

from __future__ import annotations

import sys
from pathlib import Path

MODULE = "lerobot_decowam.evaluation.scripted_policy.eval_scripted"


def scripted_eval_command(output: Path, *eval_args: str, plan: Path | None = None) -> list[str]:
    """The `lerobot-eval --policy.type=scripted` command writing into `output`; `eval_args` are the env's
    and the evaluation's options (`--env.type=pusht`, `--eval.n_episodes=2`, ...).

    Episode i of a run is seeded with `--seed` + i (LeRobot's default seed is 1000) and plays entry i
    of `plan` (see `ScriptedConfig`).
    """
    plan_arg = [] if plan is None else [f"--policy.plan={plan}"]
    return [sys.executable, "-m", MODULE, "--policy.type=scripted", "--policy.device=cpu", *plan_arg, *eval_args,
            f"--output_dir={output}"]  # fmt: skip
