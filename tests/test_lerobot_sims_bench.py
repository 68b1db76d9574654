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


def eval_part(successes, max_rewards, videos, eval_s):
    metrics = {"sum_rewards": [10 * r for r in max_rewards], "max_rewards": max_rewards, "successes": successes,
               "video_paths": videos, "predicted_video_paths": []}  # fmt: skip
    return {"per_task": [{"task_group": "aloha", "task_id": 0, "metrics": metrics}],
            "overall": {"n_episodes": len(successes), "eval_s": eval_s}}  # fmt: skip


def test_runs_on_consecutive_seeds_merge_into_one_evaluation_averaged_over_episodes():
    bench = load_script(SCRIPT, "lerobot_sims_bench")
    first = eval_part([True, False], [4, 1], ["ep0.mp4", "ep1.mp4"], 10.0)
    second = eval_part([True], [4], ["other_run_ep0.mp4"], 6.0)
    merged = bench.merged_eval_info([first, second])
    metrics = merged["per_task"][0]["metrics"]
    assert metrics["successes"] == [True, False, True] and metrics["max_rewards"] == [4, 1, 4]
    # The i-th video stays the i-th episode's: only the first run's videos are kept.
    assert metrics["video_paths"] == ["ep0.mp4", "ep1.mp4"]
    overall = merged["overall"]
    # Averaged over the 3 episodes, not over the 2 runs (which would give 75% and 3.25).
    assert overall["n_episodes"] == 3 and abs(overall["pc_success"] - 200 / 3) < 1e-9
    assert abs(overall["avg_max_reward"] - 3.0) < 1e-9 and abs(overall["avg_sum_reward"] - 30.0) < 1e-9
    assert overall["eval_s"] == 16.0 and merged["per_group"]["aloha"]["n_episodes"] == 3
