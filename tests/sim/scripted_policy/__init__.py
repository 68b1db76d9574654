"""A scripted LeRobot policy for checking simulator evaluations, and `lerobot-eval` run with it.

The policy's modules are imported as top-level modules by `eval_scripted.py` (run as a script from
this folder), never by the test process.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ...lerobot_cli import run

SCRIPT = Path(__file__).with_name("eval_scripted.py")


def scripted_eval(output: Path, *env_args: str, plan: Path | None = None, episodes: int = 1) -> dict:
    """`lerobot-eval --policy.type=scripted` on one env at a time; returns its `eval_info.json`.

    Episode i is seeded with `--seed` + i (LeRobot's default seed is 1000) and plays entry i of `plan`.
    """
    command = [
        sys.executable, str(SCRIPT), "--policy.type=scripted", "--policy.device=cpu",
        *([f"--policy.plan={plan}"] if plan is not None else []), *env_args,
        f"--eval.n_episodes={episodes}", "--eval.batch_size=1", f"--output_dir={output}",
    ]  # fmt: skip
    run(command, cwd=output.parent)
    return json.loads((output / "eval_info.json").read_text())
