"""LeRobot's distributed path (`accelerate launch` of `lerobot-train`) for both stages, as two CPU processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch
from safetensors.torch import load_file


def _launch(dataset: Path, output: Path, port: int, *extra: str) -> str:
    accelerate = Path(sys.executable).with_name("accelerate")
    command = [
        str(accelerate),
        "launch",
        "--multi_gpu",
        "--num_processes=2",
        "--num_machines=1",
        "--mixed_precision=no",
        "--dynamo_backend=no",
        f"--main_process_port={port}",
        "-m",
        "lerobot.scripts.lerobot_train",
        "--dataset.repo_id=local/toy",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
        "--policy.type=decowam",
        "--policy.preset=tiny",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--batch_size=2",
        "--num_workers=0",
        "--steps=3",
        "--save_freq=3",
        "--log_freq=1",
        "--wandb.enable=false",
        f"--output_dir={output}",
        *extra,
    ]
    result = subprocess.run(
        command,
        capture_output=True,
        text=True,
        cwd=output.parent,
        timeout=600,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout + result.stderr


def test_both_stages_train_on_two_processes(toy_dataset, tmp_path):
    log1 = _launch(toy_dataset, tmp_path / "stage1", 29611)
    assert "Effective batch size: 2 x 2 = 4" in log1
    stage1 = tmp_path / "stage1" / "checkpoints" / "last" / "pretrained_model"
    log2 = _launch(toy_dataset, tmp_path / "stage2", 29612, "--policy.stage=2", f"--policy.backbone_path={stage1}")
    assert "Effective batch size: 2 x 2 = 4" in log2 and "loss_q" in log2
    stage2 = tmp_path / "stage2" / "checkpoints" / "last" / "pretrained_model"
    from lerobot_decowam.modeling_decowam import DecowamPolicy

    state = DecowamPolicy.from_pretrained(stage2).state_dict()
    assert all(torch.equal(state[k], v) for k, v in load_file(str(stage1 / "model.safetensors")).items())
