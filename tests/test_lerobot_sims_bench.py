"""`benchmarks/lerobot_sims.py --smoke` on PushT: expert demonstrations, every model trained with no
dimension flags and evaluated, DECOWAM from its latent cache in the cached CPU layout."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .lerobot_cli import run
from .scripts import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "lerobot_sims.py"


def test_pusht_smoke_trains_and_evaluates_decowam_from_its_cache_beside_diffusion_policy(tmp_path):
    work = tmp_path / "pusht"
    run([sys.executable, str(SCRIPT), "--sim", "pusht", "--smoke", "--models", "decowam,diffusion",
         "--eval-workers", "2", "--work", str(work)], cwd=tmp_path)  # fmt: skip
    results = json.loads((work / "results.json").read_text())
    assert set(results) == {"decowam", "diffusion"}
    for row in results.values():
        assert row["steps"] == 2 and row["n_episodes"] == 1 and 0.0 <= row["avg_max_reward"] <= 1.0
    cache = json.loads((work / "latent_cache.json").read_text())
    assert Path(cache["path"]).is_file() and cache["seconds"] >= 0
    # The cache's build time counts in DECOWAM's budget.
    assert results["decowam"]["train_s"] >= cache["seconds"]
    config = json.loads(
        (work / "decowam" / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text()
    )
    assert config["policy"]["latent_cache"] == cache["path"]
    assert (config["dataset"]["video_backend"], config["optimizer"]["type"]) == ("torchcodec", "adamw_fused")
    assert config["num_workers"] == 1


def test_a_model_trains_for_its_steps_on_the_simulator_and_smoke_steps_override_them():
    bench = load_script(SCRIPT, "lerobot_sims_bench")
    sim = bench.Sim(["expert"], "local/x", [], 10, ("decowam", "act"), steps={"act": 123})
    steps = [a for a in bench.model_args(sim, "act") if a.startswith("--steps=")]
    assert steps == ["--steps=123"]
    assert [a for a in bench.model_args(sim, "act", 2) if a.startswith("--steps=")] == ["--steps=2"]
    # A model the simulator leaves alone keeps its default, and every other option stays.
    assert bench.model_args(sim, "diffusion") == bench.MODELS["diffusion"]
    assert set(bench.model_args(sim, "act")) - set(bench.MODELS["act"]) == {"--steps=123"}
