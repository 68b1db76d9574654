"""`lerobot-eval` with the scripted policy, one env at a time, from a test."""

from __future__ import annotations

import json
from pathlib import Path

from lerobot_decowam.evaluation.scripted_policy import scripted_eval_command

from ..lerobot_cli import run


def scripted_eval(output: Path, *env_args: str, plan: Path | None = None, episodes: int = 1) -> dict:
    """`lerobot-eval --policy.type=scripted` with `env_args` over `episodes`; returns its `eval_info.json`."""
    eval_args = [*env_args, f"--eval.n_episodes={episodes}", "--eval.batch_size=1"]
    run(scripted_eval_command(output, *eval_args, plan=plan), cwd=output.parent)
    return json.loads((output / "eval_info.json").read_text())
