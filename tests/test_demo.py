"""`make demo`'s job at a few steps: raw episodes -> converter -> both stages -> replay table and plots."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

DEMO = Path(__file__).resolve().parents[1] / "examples" / "demo.py"


def test_demo_runs_end_to_end(tmp_path):
    out = tmp_path / "demo"
    args = [
        "--output",
        str(out),
        "--vae-steps",
        "2",
        "--stage1-steps",
        "3",
        "--stage2-steps",
        "3",
        "--replay-samples",
        "2",
        "--episodes-per-folder",
        "1",
        "--seconds",
        "5",
    ]
    result = subprocess.run(
        [sys.executable, str(DEMO), *args],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=tmp_path,
        env={**os.environ, "HF_HUB_OFFLINE": "1"},
    )
    assert result.returncode == 0, result.stderr[-4000:]
    assert "Stage 2 (DECOWAM)" in result.stdout and "mean action" in result.stdout
    metrics = json.loads((out / "replay.json").read_text())
    assert metrics["split"] == "box_val" and len(metrics["indices"]) == 2
    for row in metrics["results"].values():
        assert row["samples"] == 2 and row["a_mse"] > 0 and row["psnr"] is not None and 0 < row["ssim"] <= 1
    stage2 = json.loads((out / "stage2" / "checkpoints" / "last" / "pretrained_model" / "config.json").read_text())
    assert stage2["load_text_encoder"] is False and stage2["text_embeddings_path"] == "text_embeddings.safetensors"
    assert (out / "stage2" / "checkpoints" / "last" / "pretrained_model" / "text_embeddings.safetensors").exists()
    for picture in ("action_chunk.png", "predicted_frames.png"):
        assert (out / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
