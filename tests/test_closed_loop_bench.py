"""The closed-loop benchmark's bookkeeping: which seeds it records and how it names a run."""

from __future__ import annotations

import json
import re
import sys
import threading
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file, save_file

from .scripts import load_script

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "closed_loop.py"


@pytest.fixture(scope="module")
def bench():
    """The script, which puts `benchmarks/` on the path for the modules it is built from."""
    return load_script(SCRIPT, "closed_loop_bench")


@pytest.fixture(scope="module")
def models(bench):
    return sys.modules["closed_loop_models"]


@pytest.fixture(scope="module")
def results(bench):
    return sys.modules["closed_loop_results"]


def seeds(ranges: list[tuple[int, int]]) -> list[int]:
    return [seed for start, count in ranges for seed in range(start, start + count)]


def test_training_seeds_skip_the_held_out_split_and_keep_the_first_80(models):
    start, count = models.VAL_SEEDS
    held_out = set(range(start, start + count))
    assert seeds(models.train_seed_ranges(80)) == list(range(models.TRAIN_SEED, models.TRAIN_SEED + 80))
    recorded = seeds(models.train_seed_ranges(240))
    assert len(recorded) == len(set(recorded)) == 240
    assert not held_out & set(recorded)
    assert recorded[:80] == seeds(models.train_seed_ranges(80))  # a larger set extends the smaller one
    assert max(recorded) < models.EVAL_SEED
    with pytest.raises(SystemExit, match="into the evaluation's"):
        models.train_seed_ranges(models.EVAL_SEED)
    with pytest.raises(SystemExit, match="--demos must be at least 1, got 0."):
        models.train_seed_ranges(0)


def test_recording_shares_split_the_training_seeds_evenly_between_workers(models):
    for demos, workers in ((160, 2), (161, 2), (80, 3), (10, 4), (3, 8)):
        shares = models.recording_shares(demos, workers)
        assert [seed for share in shares for seed in seeds(share)] == seeds(models.train_seed_ranges(demos))
        sizes = [len(seeds(share)) for share in shares]
        assert len(shares) <= workers and max(sizes) - min(sizes) <= 1
    start, count = models.VAL_SEEDS
    # 160 seeds from 100 on skip the held-out 200-203: the second share runs on both sides of them.
    assert models.recording_shares(160, 2) == [[(100, 80)], [(180, 20), (start + count, 60)]]


def test_recording_runs_every_training_seed_once_in_one_share_per_core(bench, models, monkeypatch, tmp_path):
    """`record` splits the seeds evenly between `os.cpu_count()` recorders, then records the held-out split."""
    commands: list[list[str]] = []
    monkeypatch.setattr(bench, "run", lambda command, log, env=None: commands.append(command))
    monkeypatch.setattr(bench.os, "cpu_count", lambda: 2)
    assert bench.record(tmp_path, "short", 160, ["--no-pauses"]) == tmp_path / "data"
    recorders = [c for c in commands if "lerobot_decowam.sim.legged.record" in c and "--task-folder" not in c]
    recorded = [
        (int(c[c.index("--seed") + 1]), int(c[c.index("--episodes") + 1])) for c in recorders
    ]  # in the order the two shares started them
    assert sorted(seeds(recorded)) == seeds(models.train_seed_ranges(160))
    assert all("--no-pauses" in c for c in recorders)
    assert "converters/armdog_to_lerobot.py" in commands[-1][1]


def test_evaluations_run_side_by_side_with_one_thread_each(bench, monkeypatch, tmp_path):
    """`--eval-workers 2`: two evaluations at once (the barrier breaks if they run one after the other),
    each with one intra-op thread; every model and the expert evaluated once under each perturbation."""
    barrier, lock, calls = threading.Barrier(2, timeout=10), threading.Lock(), []

    def fake_run(command: list[str], log: Path, env: dict | None = None) -> None:
        out = Path(next(arg for arg in command if arg.startswith("--output")).split("=", 1)[1])
        with lock:
            calls.append((out.name, env))
            first_two = len(calls) <= 2
        if first_two:
            barrier.wait()
        out.mkdir(parents=True)
        (out / "eval_info.json").write_text(json.dumps({"per_task": [{"metrics": {"successes": [False]}}]}))

    monkeypatch.setattr(bench, "run", fake_run)
    monkeypatch.setattr(bench, "checkpoint", lambda work, name: work / name)
    bench.evaluate_all(tmp_path, ["act", "diffusion"], 4, "PickPlaceShort-v0", ["none", "base"], workers=2)
    assert sorted(name for name, _ in calls) == sorted(
        ["act_eval", "diffusion_eval", "act_eval_base", "diffusion_eval_base", "expert_eval", "expert_eval_base"]
    )
    assert all(env == {"OMP_NUM_THREADS": "1"} for _, env in calls)


def test_a_long_runs_curve_replays_every_kth_checkpoint_and_the_last(results, tmp_path):
    def steps(folders: list[Path]) -> list[int]:
        return [int(folder.name) for folder in folders]

    saved = [tmp_path / f"{step:06d}" for step in range(1000, 91001, 1000)]  # a 90,000-step run resumed by 1000
    kept = steps(results.curve_checkpoints(saved, limit=25))
    assert kept == [*range(4000, 88001, 4000), 91000]
    assert len(kept) <= 25
    assert steps(results.curve_checkpoints(saved[:25], limit=25)) == steps(saved[:25])  # short runs: every one
    # Runs of one saving interval and similar length share their points.
    assert steps(results.curve_checkpoints(saved[:90], limit=25))[:-1] == kept[:-1]


def test_a_run_is_named_by_what_it_changes_of_the_recipe(models):
    steps = models.STAGE1_STEPS, models.STAGE2_STEPS
    assert models.recipe_label("pushed", "constant", {}, *steps) == "pushed"
    assert models.recipe_label("pushed", "constant", {}, *steps, demos=240) == "pushed_demos-240"
    label = models.recipe_label("pushed", "cosine", {"image_size": "[96,256]", "base_indices": "[]"}, 15000, 9000, 500)
    assert label == "pushed_cosine_s1-15000_s2-9000_fitvae-500_image_size-96x256_base_indices-none"
    assert models.recipe_label("pushed", "constant", {}, *steps, object_in_state=True) == "pushed_object_in_state"
    expert = {"video_dit_config": '{"patch_size":[1,1,1]}', "encode_cameras_separately": "true"}
    label = models.recipe_label("pushed", "constant", expert, *steps)
    assert label == "pushed_video_dit_config-patch_size-1x1x1_encode_cameras_separately-true"
    # A Stage 1 continued from a run on other demonstrations is named by them; on the same ones it is not.
    assert models.recipe_label("pushed", "constant", {}, *steps, stage1_demonstrations="clean") == "pushed_s1on-clean"
    assert models.recipe_label("pushed", "constant", {}, *steps, stage1_demonstrations="pushed") == "pushed"


def test_a_work_folder_names_its_demonstrations(models, tmp_path):
    task = "PickPlaceShort-v0"
    folder = tmp_path / f"{task}_pushed_protocol_no_pauses_demos-160_s1-90000"
    assert models.work_demonstrations(folder, task) == "pushed_protocol_no_pauses"  # not `pushed`, its prefix
    assert models.work_demonstrations(tmp_path / f"{task}_pushed_no_pauses", task) == "pushed_no_pauses"
    assert models.work_demonstrations(tmp_path / task, task) == "clean"
    assert models.work_demonstrations(tmp_path / "my_runs", task) is None
    assert models.work_demonstrations(tmp_path / f"{task}_pushedx", task) is None


def test_a_dataset_of_another_run_must_agree_on_the_cube_in_the_state(bench, tmp_path):
    """`--data` with and without `--object-in-state`: training on what the evaluation will not show fails at once."""
    data = tmp_path / "data"
    (data / "meta" / "armdog").mkdir(parents=True)
    (data / "meta" / "armdog" / "splits.json").write_text("{}")
    names = [f"arm_{i}" for i in range(6)] + ["gripper", "base_vx", "base_vy", "base_wz"]
    for padding, privileged in ((["pad_0", "pad_1", "pad_2"], False), (["object_x", "object_y", "object_z"], True)):
        info = {"features": {"observation.state": {"names": [*names, *padding, "pad_3"]}}}
        (data / "meta" / "info.json").write_text(json.dumps(info))
        assert bench.record(tmp_path, "short", 1, [], data, object_in_state=privileged) == data
        message = "holds the cube's position; pass --object-in-state" if privileged else "lacks the cube's position"
        with pytest.raises(SystemExit, match=message):
            bench.record(tmp_path, "short", 1, [], data, object_in_state=not privileged)


def test_every_sampling_variant_names_a_trained_checkpoint(models):
    variants = {name: spec for name, spec in models.MODELS.items() if spec["family"] == "decowam_sampling"}
    assert "decowam_stage1_control_open_loop" in variants
    assert variants["decowam_stage1_control_open_loop"]["policy"] == {"n_action_steps": 48}
    assert all(spec["evaluates"] in models.MODELS and "evaluates" not in models.MODELS[spec["evaluates"]]
               for spec in variants.values())  # fmt: skip


def test_an_averaged_checkpoint_is_sampled_again_like_a_trained_one(models, monkeypatch, tmp_path):
    monkeypatch.setattr(models, "MODELS", models.decowam_models("constant", models.RECIPE, 9000, 1000))
    variant = models.MODELS["decowam_stage2_from_mean4_replan4"]
    assert variant == {"family": "decowam_sampling", "evaluates": "decowam_stage2_from_mean4",
                       "policy": {"n_action_steps": 4}}  # fmt: skip
    # Its checkpoint is the average's, and the run whose steps it holds the average's source.
    assert models.checkpoint(tmp_path, "decowam_stage1_mean4_noise0").parents[2] == tmp_path / "decowam_stage1_mean4"
    assert models.run_of("decowam_stage1_mean4_noise0") == "decowam_stage1"
    names = list(models.MODELS)
    assert names.index("decowam_stage2_from_mean4") < names.index("decowam_stage2_from_mean4_replan4")


def test_the_held_out_split_gets_the_experts_own_options_and_none_of_its_perturbations(models):
    options = models.DEMONSTRATIONS["pushed_coordinated"]
    assert models.expert_options(options) == ["--no-pauses", "--reach-within", "0.03"]
    assert models.expert_options(models.DEMONSTRATIONS["pushed"]) == []
    # A docking error is the expert's, but drawn per episode like a perturbation: the split has none.
    assert models.expert_options(models.DEMONSTRATIONS["pushed_dock_error_no_pauses"]) == ["--no-pauses"]


def test_a_resumed_run_from_a_checkpoint_not_evaluated_here_starts_from_its_curve(results, monkeypatch, tmp_path):
    """The control continues Stage 1's curve and losses, also where Stage 1 was only copied into the folder."""
    # A resumed run's folder holds the checkpoints it resumed from; its log only its own steps.
    points = {"decowam_stage1": [1000, 2000], "decowam_stage1_control": [1000, 2000, 3000]}

    def replay_curve(work, data, name):
        return {"steps": points[name], "a_mse": [0.1] * len(points[name])}

    monkeypatch.setattr(results, "replay_curve", replay_curve)
    monkeypatch.setattr(results, "logged_losses", lambda work, name: {"loss": [(points[name][-1], 1.0)]})
    curves: dict = {}
    curve = results.learning_curves(tmp_path, tmp_path, "decowam_stage1_control", curves)
    assert set(curves) == {"decowam_stage1"}  # computed on the way, and kept
    assert curve["steps"] == [1000, 2000, 3000]
    assert curves["decowam_stage1"]["losses"]["loss"] == [(2000, 1.0)]
    assert curve["losses"]["loss"] == [(2000, 1.0), (3000, 1.0)]


def test_a_weight_average_is_a_checkpoint_at_its_runs_steps_and_budget(bench, models, tmp_path):
    """`*_mean4` averages the run's last 4 saved checkpoints into its own folder, with the run's time."""
    from safetensors.torch import load_file, save_file

    run = tmp_path / "decowam_stage1_control"
    for step in range(1, 7):
        saved = run / "checkpoints" / f"{step * 1000:06d}" / "pretrained_model"
        saved.mkdir(parents=True)
        (saved / "config.json").write_text('{"type": "decowam"}')
        (saved / "train_config.json").write_text(json.dumps({"steps": step * 1000}))
        save_file({"w": torch.full((2,), float(step))}, str(saved / "model.safetensors"))
    (run / "checkpoints" / "last").symlink_to("006000")
    (tmp_path / "decowam_stage1_control.train_seconds").write_text("1234")
    name = f"decowam_stage1_control_mean{models.AVERAGED}"
    assert models.MODELS[name]["averages"] == "decowam_stage1_control"
    assert bench.train(tmp_path, tmp_path, name) == 1234.0
    averaged = models.checkpoint(tmp_path, name)
    assert torch.equal(load_file(str(averaged / "model.safetensors"))["w"], torch.full((2,), 4.5))  # 3..6
    assert json.loads((averaged / "train_config.json").read_text())["steps"] == 6000
    assert models.is_trained(tmp_path, name) and models.run_of(name) == "decowam_stage1_control"
    # Stage 2 on the averaged backbone trains as Stage 2 does, from the latent cache.
    on_average = models.decowam_models("constant", stage1_steps=9000)[f"decowam_stage2_from_mean{models.AVERAGED}"]
    assert on_average["backbone"] == f"decowam_stage1_mean{models.AVERAGED}"
    assert on_average["args"] == models.MODELS["decowam_stage2"]["args"]
    assert on_average["family"] in models.DECOWAM_FAMILIES


def test_a_weight_averages_curve_follows_its_runs_curve_and_losses(models, results, monkeypatch, tmp_path):
    points = {"decowam_stage1": [1000, 2000], "decowam_stage1_mean4": [2000]}

    def replay_curve(work, data, name):
        return {"steps": points[name], "a_mse": [0.2 if name == "decowam_stage1" else 0.1] * len(points[name])}

    monkeypatch.setattr(results, "replay_curve", replay_curve)

    def logged_losses(work, name):
        if name != "decowam_stage1":
            raise FileNotFoundError(f"{name}.log")  # an average trains nothing, so it has no log
        return {"loss": [(2000, 1.0)]}

    monkeypatch.setattr(results, "logged_losses", logged_losses)
    monkeypatch.setitem(
        models.MODELS,
        "decowam_stage1_mean4",
        models.decowam_models("constant", stage1_steps=9000)["decowam_stage1_mean4"],
    )
    curve = results.learning_curves(tmp_path, tmp_path, "decowam_stage1_mean4", {})
    assert curve["steps"] == [1000, 2000, 2000] and curve["a_mse"] == [0.2, 0.2, 0.1]  # its own point last
    assert curve["losses"] == {"loss": [(2000, 1.0)]}


def test_only_runs_that_save_enough_checkpoints_are_averaged(models):
    built = models.decowam_models("constant", stage1_steps=3000, stage2_steps=1000)
    averaged = {name for name, spec in built.items() if "averages" in spec}
    assert averaged == {f"decowam_stage1_control_mean{models.AVERAGED}"}  # 4000 steps; Stage 1 3000, Stage 2 1000
    assert f"decowam_stage2_from_mean{models.AVERAGED}" not in built  # its backbone is not averaged
    built = models.decowam_models("constant", stage1_steps=9000, stage2_steps=4000)
    assert f"decowam_stage2_mean{models.AVERAGED}" in built and f"decowam_stage1_mean{models.AVERAGED}" in built


def test_a_model_asked_for_alone_trains_the_runs_it_starts_from_first(bench, models, monkeypatch, tmp_path):
    """`--models decowam_stage2_from_mean4` alone: Stage 1 first (the average's source), then its average,
    then Stage 2 on the average; the control alone then resumes that Stage 1. `lerobot-train` is replaced
    by a writer of the checkpoints a run leaves, so the order and the paths between the runs are checked."""
    monkeypatch.setattr(models, "MODELS", models.decowam_models("constant", models.RECIPE, 4000, 1000))
    monkeypatch.setattr(bench, "MODELS", models.MODELS)
    data = tmp_path / "data"
    (data / "meta" / "armdog").mkdir(parents=True)
    (data / "meta" / "armdog" / "splits.json").write_text(json.dumps({"splits": {"train": {"episode_indices": [0]}}}))
    commands: list[list[str]] = []
    layouts: list[dict | None] = []

    def lerobot_train(command: list[str], log: Path, env: dict | None = None) -> None:
        commands.append(command)
        layouts.append(env)
        out = Path(next(arg for arg in command if arg.startswith("--output_dir=")).partition("=")[2])
        steps = int(next(arg for arg in reversed(command) if arg.startswith("--steps=")).partition("=")[2])
        for step in range(models.SAVE_FREQ, steps + 1, models.SAVE_FREQ):
            folder = out / "checkpoints" / f"{step:06d}" / "pretrained_model"
            folder.mkdir(parents=True, exist_ok=True)
            (folder / "train_config.json").write_text(json.dumps({"steps": step}))
            (folder / "config.json").write_text(json.dumps({"type": "decowam"}))
            save_file({"weight": torch.full((2,), float(step))}, folder / "model.safetensors")
        last = out / "checkpoints" / "last"
        last.unlink(missing_ok=True)
        last.symlink_to(f"{steps:06d}")

    monkeypatch.setattr(bench, "run", lerobot_train)
    cache = tmp_path / "latents.safetensors"
    bench.train(tmp_path, data, "decowam_stage2_from_mean4", cache)
    outputs = [next(arg for arg in command if arg.startswith("--output_dir=")) for command in commands]
    assert outputs == [f"--output_dir={tmp_path / name}" for name in ("decowam_stage1", "decowam_stage2_from_mean4")]
    average = models.checkpoint(tmp_path, "decowam_stage1_mean4")
    assert load_file(average / "model.safetensors")["weight"].tolist() == [2500.0, 2500.0]  # steps 1000-4000
    assert f"--policy.backbone_path={average}" in commands[1]
    bench.train(tmp_path, data, "decowam_stage1_control", cache)  # resumes the Stage 1 that is now there
    assert "--resume=true" in commands[2] and len(commands) == 3
    # Every run from the cache trains in the cached CPU layout; a resumed one keeps its saved options.
    for command in commands[:2]:
        assert f"--policy.latent_cache={cache}" in command and "--dataset.video_backend=torchcodec" in command
    assert layouts == [{"OMP_NUM_THREADS": "1"}] * 3


def interval(step: int) -> str:
    """One `lerobot-train` interval as LeRobot 0.6.1 logs it at `step`, after its progress bar."""
    bar = f"Training:   1%|          | {step}/4000 [{step // 600:02d}:{step // 10 % 60:02d}<1:00:00, 10.00step/s]"
    return f"{bar}INFO 2026-12-24 04:22:17 ot_train.py:641 step:{step} loss:1.000 updt_s:0.085 data_s:0.009\n"


def test_an_interrupted_run_resumes_from_its_last_checkpoint_with_its_log_and_time_to_there(
    bench, models, results, monkeypatch, tmp_path
):
    """A Stage 1 stopped at step 2500 with its last checkpoint at 2000: the benchmark run again resumes it
    there, its log keeps the 20 intervals up to 2000 before the resumed ones (the learning curve counts
    each step once), and its wall time adds the 200 s its progress bar showed at 2000."""
    monkeypatch.setattr(models, "MODELS", models.decowam_models("constant", models.RECIPE, 4000, 1000))
    monkeypatch.setattr(bench, "MODELS", models.MODELS)
    data = tmp_path / "data"
    (data / "meta" / "armdog").mkdir(parents=True)
    (data / "meta" / "armdog" / "splits.json").write_text(json.dumps({"splits": {"train": {"episode_indices": [0]}}}))
    out = tmp_path / "decowam_stage1"
    for step in (1000, 2000):
        (out / "checkpoints" / f"{step:06d}" / "pretrained_model").mkdir(parents=True)
    (out / "checkpoints" / "last").symlink_to("002000")
    stopped = "".join(interval(step) for step in range(100, 2600, 100))
    (tmp_path / "decowam_stage1.log").write_text("start-up\n" + stopped)
    commands: list[list[str]] = []

    def lerobot_train(command: list[str], log: Path, env: dict | None = None, append: bool = False) -> None:
        commands.append(command)
        assert append  # after the log cut at the checkpoint, which a stop during this run keeps
        with log.open("a") as handle:
            handle.write("".join(interval(step) for step in range(2100, 4100, 100)))
        (out / "checkpoints" / "004000" / "pretrained_model").mkdir(parents=True)
        (out / "checkpoints" / "last").unlink()
        (out / "checkpoints" / "last").symlink_to("004000")

    monkeypatch.setattr(bench, "run", lerobot_train)
    seconds = bench.train(tmp_path, data, "decowam_stage1", tmp_path / "latents.safetensors")
    config = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    assert len(commands) == 1 and "--resume=true" in commands[0] and f"--config_path={config}" in commands[0]
    assert f"--policy.latent_cache={tmp_path / 'latents.safetensors'}" in commands[0]
    steps = [step for step, _ in results.logged_intervals(tmp_path, "decowam_stage1")]
    assert steps == list(range(100, 4100, 100))
    logged = re.findall(r"step:(\d+)", (tmp_path / "decowam_stage1.log").read_text())
    assert [int(step) for step in logged] == steps  # 2100-2500 once, from the resumed run
    assert 200 <= seconds < 260 and (tmp_path / "decowam_stage1.train_seconds").read_text() == f"{seconds:.0f}"


def test_a_run_resumed_and_stopped_again_counts_the_time_of_every_run_to_its_checkpoint(models):
    """Steps 100-3000 in a first run (its bar at 300 s), then a resumed run from 3000 whose bar counts
    from 0 again, stopped after its checkpoint at 5000 (its bar at 200 s there): 500 s to step 5000."""
    first = "".join(interval(step) for step in range(100, 3100, 100))
    resumed = "".join(interval(step - 3000) for step in range(3100, 5600, 100))
    kept, seconds = models.log_until_checkpoint(first + resumed, 5000)
    assert seconds == 500 and kept.count("loss:") == 50


def test_a_log_without_the_intervals_up_to_its_checkpoint_is_refused_in_one_sentence(models):
    expected = r"holds 3 logged intervals, not the 20 up to its last checkpoint at step 2000"
    with pytest.raises(SystemExit, match=expected):
        models.log_until_checkpoint("".join(interval(step) for step in (100, 200, 300)), 2000)


def finished_run(folder: Path, steps: int, policy: dict, log: str, seconds: int) -> Path:
    """A work folder's finished run as `lerobot-train` and the bench leave it: checkpoints, log, wall time."""
    for step in range(steps - 2000, steps + 1, 1000):
        model = folder / "checkpoints" / f"{step:06d}" / "pretrained_model"
        model.mkdir(parents=True)
        (model / "config.json").write_text(json.dumps(policy))
        (model / "train_config.json").write_text(json.dumps({"steps": steps, "policy": policy}))
    (folder / "checkpoints" / "last").symlink_to(f"{steps:06d}")
    (folder.parent / f"{folder.name}.log").write_text(log)
    (folder.parent / f"{folder.name}.train_seconds").write_text(str(seconds))
    return folder


def fitted(folder: Path, weights: bytes) -> Path:
    """A VAE folder as `decowam-fit-vae` writes it: its weights under `vae/` and `fit_vae.json`."""
    (folder / "vae").mkdir(parents=True)
    (folder / "vae" / "diffusion_pytorch_model.safetensors").write_bytes(weights)
    (folder / "fit_vae.json").write_text(json.dumps({"seconds": 840}))
    return folder


@pytest.fixture
def other_folder(bench, models, monkeypatch, tmp_path):
    """Another work folder with a Stage 1 of 9000 steps and its control resumed to 10,000, both on
    that folder's fitted VAE; and this folder, with a dataset and every `lerobot-train` recorded."""
    monkeypatch.setattr(models, "MODELS", models.decowam_models("constant", models.RECIPE, 9000, 1000))
    monkeypatch.setattr(bench, "MODELS", models.MODELS)
    before, work = tmp_path / "before", tmp_path / "work"
    policy = {"vae_model_id": str(fitted(before / "tiny_vae", b"fitted weights"))}
    finished_run(before / "decowam_stage1", 9000, policy, "stage 1 steps 0-9000\n", 3000)
    source = finished_run(before / "decowam_stage1_control", 10000, policy, "steps 9000-10000\n", 3400)
    commands: list[list[str]] = []

    def lerobot_train(command: list[str], log: Path, env: dict | None = None) -> None:
        commands.append(command)
        log.write_text("steps 10000-15000\n")

    monkeypatch.setattr(bench, "run", lerobot_train)
    data = work / "data"
    (data / "meta" / "armdog").mkdir(parents=True)
    (data / "meta" / "armdog" / "splits.json").write_text(json.dumps({"splits": {"train": {"episode_indices": [0]}}}))
    return source, work, data, commands


def vae_of(model: Path) -> tuple[str, str]:
    """The VAE a checkpoint's `config.json` and `train_config.json` name."""
    train_config = json.loads((model / "train_config.json").read_text())
    return json.loads((model / "config.json").read_text())["vae_model_id"], train_config["policy"]["vae_model_id"]


def test_a_stage1_continued_from_another_folders_control_keeps_its_history(bench, models, other_folder):
    """`--stage1-from`: the other folder's control (itself a resumed Stage 1) continued to N steps here,
    with both runs' logs before its own, their wall time added, and this folder's copy of the VAE."""
    source, work, data, commands = other_folder
    with pytest.raises(SystemExit, match=r"has trained 10000 steps, so --stage1-steps must be at least that; got 9000"):
        models.continued_run(source, 9000)
    with pytest.raises(SystemExit, match=r"is not a finished run of a work folder: expected checkpoints/last/"):
        models.continued_run(source.parent / "tiny_vae", 15000)
    models.MODELS["decowam_stage1"] = models.continued_run(source, 15000)
    bench.taken_vae(work, source, 2000)
    elapsed = bench.train(work, data, "decowam_stage1")
    (command,) = commands
    assert f"--config_path={work / 'decowam_stage1/checkpoints/last/pretrained_model/train_config.json'}" in command
    assert "--resume=true" in command and "--steps=15000" in command
    assert f"--dataset.root={data}" in command and "--dataset.episodes=[0]" in command  # this folder's demonstrations
    assert (work / "decowam_stage1.log").read_text() == "stage 1 steps 0-9000\nsteps 9000-10000\nsteps 10000-15000\n"
    assert 3400 <= elapsed < 3460 and float((work / "decowam_stage1.train_seconds").read_text()) == round(elapsed)
    # Every copied checkpoint now loads this folder's copy of the VAE, whose fit this folder counts.
    copied = sorted((work / "decowam_stage1" / "checkpoints").glob("0*/pretrained_model"))
    assert len(copied) == 3 and {vae_of(model) for model in copied} == {(str(work / "tiny_vae"),) * 2}
    assert (work / "tiny_vae" / "fit_vae.json").read_text() == (source.parent / "tiny_vae" / "fit_vae.json").read_text()
    assert (source / "checkpoints" / "last").resolve().name == "010000"  # the source is left as it was
    assert vae_of(source / "checkpoints" / "last" / "pretrained_model") == (str(source.parent / "tiny_vae"),) * 2


def test_a_stage1_taken_from_another_folder_at_its_own_steps_is_not_trained_again(bench, models, other_folder):
    source, work, data, commands = other_folder
    models.MODELS["decowam_stage1"] = models.continued_run(source, 10000)
    bench.taken_vae(work, source, 2000)
    elapsed = bench.train(work, data, "decowam_stage1")
    assert commands == []
    assert (work / "decowam_stage1.log").read_text() == "stage 1 steps 0-9000\nsteps 9000-10000\n"
    assert 3400 <= elapsed < 3410  # the source's wall time, not that of the copy
    assert (
        vae_of(work / "decowam_stage1" / "checkpoints" / "last" / "pretrained_model") == (str(work / "tiny_vae"),) * 2
    )
    assert models.is_trained(work, "decowam_stage1")


def test_a_stage1_from_another_folder_needs_its_vae_and_says_so_in_one_sentence(bench, other_folder):
    source, work, _, _ = other_folder
    with pytest.raises(SystemExit, match=r"was trained with the fitted VAE .*tiny_vae; pass --fit-vae\.$"):
        bench.taken_vae(work, source, 0)
    fitted(work / "tiny_vae", b"weights fitted again")  # the same fit run again gives other weights
    with pytest.raises(SystemExit, match=r"tiny_vae is not the VAE --stage1-from .* was trained with .*; remove it\.$"):
        bench.taken_vae(work, source, 2000)


def test_the_protocol_sized_pushes_of_the_demonstrations_are_those_bdp_sr_measures_under(models):
    from lerobot_decowam.sim.legged.perturbation import PerturbationOptions
    from lerobot_decowam.sim.legged.record import parse_options

    options = models.DEMONSTRATIONS["pushed_protocol_no_pauses"]
    pushed = parse_options(options[options.index("--perturbation") + 1], PerturbationOptions, "--perturbation")
    assert pushed == PerturbationOptions(kind="base")  # `--env.perturbation.kind=base` with its default sizes
    small = models.DEMONSTRATIONS["pushed_no_pauses"]
    assert options == [*small[:1], options[1], *small[2:]]  # otherwise the demonstrations of pushed_no_pauses
