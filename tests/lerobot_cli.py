"""Run LeRobot's own command-line entry points in a subprocess, as a user would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "MUJOCO_GL": "egl"}


def run(command: list[str], cwd: Path, timeout: int = 900) -> str:
    """Run `command`; fail the test with the end of stderr if it fails; return stdout + stderr."""
    result = subprocess.run(command, capture_output=True, text=True, cwd=cwd, env=ENV, timeout=timeout)
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout + result.stderr


def train_args(
    dataset: Path, repo_id: str, output: Path, steps: int = 2, *extra: str, policy: str = "decowam"
) -> list[str]:
    """`lerobot-train` arguments for a short CPU run on a local dataset: the tiny DECOWAM preset, or
    with `policy` another LeRobot policy whose type and options `extra` gives."""
    chosen = ["--policy.type=decowam", "--policy.preset=tiny"] if policy == "decowam" else []
    return [
        "-m", "lerobot.scripts.lerobot_train",
        f"--dataset.repo_id={repo_id}", f"--dataset.root={dataset}", "--dataset.video_backend=pyav",
        *chosen, "--policy.device=cpu", "--policy.push_to_hub=false",
        "--batch_size=2", "--num_workers=0", f"--steps={steps}", f"--save_freq={steps}", "--log_freq=1",
        "--wandb.enable=false", f"--output_dir={output}", *extra,
    ]  # fmt: skip


def lerobot_train(
    dataset: Path, repo_id: str, output: Path, *extra: str, steps: int = 2, policy: str = "decowam"
) -> tuple[Path, str]:
    """Train in a subprocess; returns the last checkpoint's `pretrained_model` directory and the log."""
    log = run([sys.executable, *train_args(dataset, repo_id, output, steps, *extra, policy=policy)], cwd=output.parent)
    return output / "checkpoints" / "last" / "pretrained_model", log


def accelerate_train(
    dataset: Path, repo_id: str, output: Path, port: int, *extra: str, steps: int = 2
) -> tuple[Path, str]:
    """The same run under `accelerate launch` with two processes (CPU: forced by `--policy.device=cpu`)."""
    accelerate = str(Path(sys.executable).with_name("accelerate"))
    launcher = [accelerate, "launch", "--multi_gpu", "--num_processes=2", "--num_machines=1",
                "--mixed_precision=no", "--dynamo_backend=no", f"--main_process_port={port}"]  # fmt: skip
    log = run([*launcher, *train_args(dataset, repo_id, output, steps, *extra)], cwd=output.parent)
    return output / "checkpoints" / "last" / "pretrained_model", log


def lerobot_eval(checkpoint: Path, output: Path, *env_args: str, episodes: int = 1, batch_size: int = 1) -> str:
    """Evaluate in a subprocess; `batch_size` > 1 runs LeRobot's asynchronous vector env (one process per env)."""
    return run(
        [sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint}", *env_args,
         f"--eval.n_episodes={episodes}", f"--eval.batch_size={batch_size}", "--policy.device=cpu",
         f"--output_dir={output}"],
        cwd=output.parent,
    )  # fmt: skip


def lerobot_rollout(checkpoint: Path, cwd: Path, *args: str) -> str:
    """Deploy `checkpoint` with LeRobot's `lerobot-rollout` (no sounds, no return to the initial pose)."""
    rollout = str(Path(sys.executable).with_name("lerobot-rollout"))
    return run(
        [rollout, f"--policy.path={checkpoint}", "--device=cpu", "--play_sounds=false",
         "--return_to_initial_position=false", *args],
        cwd=cwd,
    )  # fmt: skip
