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
    work.mkdir()
    # A model measured by an earlier run keeps its row; the models run now add theirs.
    earlier = {"steps": 7, "train_s": 60.0, "pc_success": 50.0, "avg_max_reward": 0.5, "n_episodes": 2,
               "stage_counts": [], "videos": {}}  # fmt: skip
    (work / "results.json").write_text(json.dumps({"act": earlier}))
    run([sys.executable, str(SCRIPT), "--sim", "pusht", "--smoke", "--models", "mean,decowam,diffusion",
         "--eval-workers", "2", "--work", str(work)], cwd=tmp_path)  # fmt: skip
    results = json.loads((work / "results.json").read_text())
    assert set(results) == {"act", "mean", "decowam", "diffusion"} and results["act"] == earlier
    for name in ("mean", "decowam", "diffusion"):
        row = results[name]
        assert row["n_episodes"] == 1 and 0.0 <= row["avg_max_reward"] <= 1.0
        assert row["steps"] == (None if name == "mean" else 2)
        assert row["videos"] == {}  # a smoke run publishes none
    # The baseline held the demonstrations' mean action through its episode, with nothing trained.
    mean = json.loads((work / "data" / "meta" / "stats.json").read_text())["action"]["mean"]
    assert json.loads((work / "mean_action_plan.json").read_text()) == [[mean]]
    assert results["mean"]["train_s"] == 0.0 and not (work / "mean").exists()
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


def test_a_model_takes_its_options_on_the_simulator_and_smoke_steps_override_its_steps():
    bench = load_script(SCRIPT, "lerobot_sims_bench")
    options = {"act": ("--steps=123",), "diffusion": ("--policy.resize_shape=[120,160]", "--policy.horizon=32")}
    sim = bench.Sim(["expert"], "local/x", [], 10, options=options)
    steps = [a for a in bench.model_args(sim, "act") if a.startswith("--steps=")]
    assert steps == ["--steps=123"]
    assert [a for a in bench.model_args(sim, "act", 2) if a.startswith("--steps=")] == ["--steps=2"]
    # An option of the same name is replaced in place, a new one added, and every other option stays.
    assert set(bench.model_args(sim, "act")) - set(bench.MODELS["act"]) == {"--steps=123"}
    diffusion = bench.model_args(sim, "diffusion")
    assert len(diffusion) == len(bench.MODELS["diffusion"]) + 1
    assert "--policy.horizon=32" in diffusion and "--policy.horizon=16" not in diffusion
    assert set(diffusion) - set(bench.MODELS["diffusion"]) == set(options["diffusion"])
    # A model the simulator leaves alone keeps its defaults.
    assert bench.model_args(sim, "decowam") == bench.MODELS["decowam"]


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


def test_the_table_counts_the_episodes_reaching_each_reward_stage_and_links_each_models_videos():
    bench = load_script(SCRIPT, "lerobot_sims_bench")
    info = eval_part([False, True, False], [2, 4, 0], [], 1.0)
    assert bench.stage_counts(info, (1, 2, 3, 4)) == [2, 2, 1, 1]
    assert bench.stage_counts(info, ()) == []
    row = {"steps": 10, "train_s": 600.0, "pc_success": 100 / 3, "avg_max_reward": 2.0, "n_episodes": 3,
           "stage_counts": [2, 2, 1, 1], "videos": {"success": "aloha_m_success.mp4"}}  # fmt: skip
    staged = bench.Sim(["expert"], "local/x", [], 10, reward_stages=(1, 2, 3, 4))
    head, _, line = bench.results_table(staged, {"m": row})
    assert head.split("|")[-3].strip() == "episodes reaching reward 1/2/3/4"
    assert line == ("| m | 10 | 10 | 3 | 33 | 2.000 | 2/2/1/1 | "
                    "[success](benchmarks/figures/aloha_m_success.mp4) |")  # fmt: skip
    # A baseline comes first, named as a row, with no steps or training time.
    baseline = {**row, "steps": None, "train_s": 0.0, "videos": {}}
    lines = bench.results_table(staged, {"m": row, "mean": baseline})
    assert lines[2] == "| always the mean action |  |  | 3 | 33 | 2.000 | 2/2/1/1 |  |" and lines[3] == line
    # Without stages (PushT's reward is the goal's coverage) the column is left out.
    unstaged = bench.Sim(["expert"], "local/x", [], 10)
    assert len(bench.results_table(unstaged, {"m": row})[2].split("|")) == len(line.split("|")) - 1


def test_training_time_counts_every_step_not_only_the_logged_intervals(tmp_path):
    bench = load_script(SCRIPT, "lerobot_sims_bench")
    # 350 steps logged every 100: three intervals are logged, and 350 steps were trained.
    lines = [f"step:{k}00 smpl:{k}K ep:1 epch:0.5 loss:0.4 grdn:1.0 lr:1.0e-04 updt_s:{u} data_s:0.05"
             for k, u in ((1, 4.55), (2, 4.65), (3, 4.75))]  # fmt: skip
    log = tmp_path / "act.log"
    log.write_text("INFO start\n" + "\n".join(lines) + "\n")
    assert abs(bench.step_seconds(log, 350) - 350 * 4.7) < 1e-9
