"""The closed-loop benchmark on the simulated legged manipulator (`make bench`; hours on a 2-core CPU).

    python benchmarks/closed_loop.py [--task PickPlaceShort-v0] [--models decowam,act,diffusion]
        [--work outputs/bench/TASK] [--episodes 50] [--demos 80]
        [--demonstrations clean|recovery|pushed|dock_error|pushed_dock_error|pushed_docked|pushed_no_pauses|
         pushed_protocol_no_pauses|pushed_coordinated|pushed_dock_error_no_pauses]
        [--schedule constant|cosine] [--perturbations base,cube] [--no-latent-cache]
        [--stage1-steps 3000] [--stage2-steps 1000] [--set FIELD=VALUE ...] [--fit-vae STEPS] [--data DIR]
        [--stage1-from RUN] [--peer-steps act=STEPS] [--peer-steps diffusion=STEPS] [--object-in-state]
        [--eval-workers 1]

1. records expert demonstrations of `--task` (`--demos` training seeds from 100 around the held-out
   replay seeds 200-203) and converts them with the ARMDOG converter;
2. trains every model with `lerobot-train` (`closed_loop_models.MODELS`: DECOWAM Stage 1 for N steps, Stage 1 resumed
   to N+M steps as the control for the extra training, Stage 2 from the N-step checkpoint for M
   steps; LeRobot's ACT and Diffusion Policy without ImageNet weights), DECOWAM from the
   dataset's VAE latents, encoded once (`latent_cache`; `--no-latent-cache` decodes and encodes
   every sample's clip instead, as the runs before it did);
3. evaluates each with `lerobot-eval` on `--episodes` seeds from 1000 on, which no demonstration
   uses, then again on the same seeds under each of `--perturbations` (`PERTURBATIONS`: the base
   pushed, the cube taken), as the privileged expert is (`--eval-workers` of them side by side,
   one a core), replays the saved checkpoints (every k-th of a long run, at most 25, and the last) on
   the held-out split, and checks with `decowam-start-commands` whether each final checkpoint's first
   base commands follow its cameras (the table's start gain);
4. writes `stage_progress.*` (cumulative stage progress per model), `measures.*` (the paper's
   Table VII from the env's episode records: success, mean completion time, BD-SR, WBCM-SR,
   BDP-SR, AR-SR) and `train_seconds.json` into `--work`, and the task's section of BENCHMARKS.md
   (`closed_loop_results`: training budgets, learning curves and tables).

A step whose output already exists is skipped and a training run stopped part way resumes from its
last saved checkpoint, so an interrupted benchmark continues where it stopped, and `--models
decowam` runs one family alone (about two hours); `--models` also takes model names
(`decowam_stage1`). `--demonstrations recovery` records `RECOVERY` demonstrations instead: half of
them have the cube taken from the gripper just after the lift, so the expert's new attempt is
recorded, and every command is executed with small arm noise (`record --command-noise`);
`--demonstrations pushed` records `PUSHED`: half of them have the base pushed off its way to the
docking pose, and the expert drives back; `dock_error` has the expert dock off its docking pose in
half of them and grasp from there (`record --dock-error`), `pushed_dock_error` both; `pushed_docked`
pushes every base once, half on the way to the dock as `pushed` does and half just after docking,
where the expert's arm makes up for the push; `pushed_no_pauses` is `pushed` without the expert's
pauses (`record --no-pauses`), `pushed_protocol_no_pauses` the same with pushes of BDP-SR's size (10
cm and 0.15 rad instead of 5 cm and 0.04), and `pushed_coordinated` `pushed_no_pauses` with the arm
descending while the base docks (`record --reach-within 0.03`); `pushed_dock_error_no_pauses` is
`pushed_no_pauses` with the imperfect docks of `dock_error` as well. `--schedule cosine` decays
DECOWAM's learning rate over each run. `--models decowam_sampling` evaluates and replays the DECOWAM
checkpoints again with deterministic sampling (`--policy.action_noise_scale=0`,
`decowam_stage1_noise0`), replanning every 4, 16 or 24 actions (`--policy.n_action_steps=4`,
`decowam_stage1_replan4`; `replan16`, `replan24`) or only after the whole chunk
(`--policy.n_action_steps=48`, `open_loop`), fresh sampling noise for every chunk
(`--policy.inference_seed=null`, `decowam_stage1_fresh_noise`) or 20 denoising steps instead of 10
(`--policy.num_inference_steps=20`, `denoise20`), without training; the control's, Stage 2's and the
averages' checkpoints likewise (`decowam_stage1_control_open_loop`,
`decowam_stage2_from_mean4_noise0`). `--models decowam_averaged` evaluates the mean weights of the
last 4 checkpoints of each run of at least 4000 steps (`decowam_stage1_control_mean4`,
`decowam-average-checkpoints`), a checkpoint at the run's steps, and Stage 2 on the averaged N-step
backbone (`decowam_stage2_from_mean4`, against `decowam_stage1_control_mean4`). Each set of
demonstrations and schedule has its own BENCHMARKS.md section, and so has each change of the recipe:
`--stage1-steps`/`--stage2-steps` (N and M) or `--set FIELD=VALUE` (a DECOWAM policy field, e.g.
`--set 'image_size=[96,256]'`; its own latent cache) or `--fit-vae STEPS` (the `tiny` VAE fitted to
the training frames, `decowam-fit-vae`). `--data` trains on the dataset another work folder
recorded, so a change of the recipe compares on the same demonstrations without recording them
again, and `--stage1-from RUN` continues a finished run of another work folder (its
`decowam_stage1_control`, say) to `--stage1-steps` as this folder's Stage 1, optimizer state
included, its wall time and logs counted as a run of those steps would be, or takes it as it is
where it trained those steps already; its fitted VAE (`--fit-vae`) is copied with it, fit time
included, since a VAE fitted again would give other latents; a run it continues on other
demonstrations names them in this folder's section (`..._s1on-pushed_no_pauses`). `--peer-steps
act=1000` trains ACT (or Diffusion Policy) for other steps than its default, to match the wall-clock
budget of a DECOWAM run. `--object-in-state` records and converts the demonstrations with the cube's
position in the base frame in state channels 10-12 and evaluates every model with it
(`--env.object_in_state=true`): a privileged diagnostic of whether the models fail to see the cube
or fail to act on it."""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from closed_loop_models import (  # noqa: E402
    DECOWAM_FAMILIES,
    DECOWAM_MODEL_FAMILIES,
    DEMONSTRATIONS,
    DEMOS,
    EVAL_SEED,
    LOG_FREQ,
    MODELS,
    RECIPE,
    REPO_ID,
    SAVE_FREQ,
    SCHEDULES,
    STAGE1_STEPS,
    STAGE2_STEPS,
    VAL_SEEDS,
    checkpoint,
    continued_run,
    decowam_models,
    expert_options,
    is_trained,
    log_until_checkpoint,
    reached_step,
    recipe_label,
    recording_shares,
    run_logs,
    run_of,
    trained,
    work_demonstrations,
)
from closed_loop_results import EXPERT, learning_curves, plot_curves, run_label, start_gains, update_benchmarks_md  # noqa: E402
from common import (  # noqa: E402
    CACHED_LAYOUT_ARGS,
    CACHED_LAYOUT_ENV,
    EVAL_BATCH,
    PARALLEL_EVAL_ENV,
    REPO,
    field_option,
    latent_cache,
    run,
)


def record(
    work: Path, variant: str, demos: int, options: list[str], data: Path | None = None, object_in_state: bool = False
) -> Path:
    """The converted demonstrations in `work/data`, recorded unless there; `data`, a dataset this
    benchmark recorded for another work folder, is used instead where given. With `object_in_state`
    the converter puts the cube's recorded position into the state (`--object-in-state`)."""
    if data is not None:
        if not (data / "meta" / "armdog" / "splits.json").is_file():
            raise SystemExit(f"--data {data} is not a dataset recorded by this benchmark (no meta/armdog/splits.json).")
        names = json.loads((data / "meta" / "info.json").read_text())["features"]["observation.state"]["names"]
        if object_in_state and "object_x" not in names:
            raise SystemExit(f"--data {data}: its state lacks the cube's position, which --object-in-state needs.")
        if not object_in_state and "object_x" in names:
            raise SystemExit(f"--data {data}: its state holds the cube's position; pass --object-in-state to use it.")
        return data
    data = work / "data"
    if (data / "meta" / "info.json").is_file():
        return data
    raw = work / "raw"
    python = [sys.executable, "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(raw), "--variant", variant]

    # The seeds are shared out evenly, one recording process a core at a time.
    def record_share(i: int, runs: list[tuple[int, int]]) -> None:
        for j, (start, count) in enumerate(runs):
            run([*python, "--episodes", str(count), "--seed", str(start), *options],
                work / ("record_train.log" if i == j == 0 else f"record_train_{i}_{j}.log"))  # fmt: skip

    workers = os.cpu_count() or 1
    with ThreadPoolExecutor(max_workers=workers) as pool:
        shares = [pool.submit(record_share, i, runs) for i, runs in enumerate(recording_shares(demos, workers))]
        for share in shares:
            share.result()
    # The held-out split is unperturbed, but shows the same expert: without pauses where the demonstrations are.
    expert = expert_options(options)
    run([*python, "--episodes", str(VAL_SEEDS[1]), "--seed", str(VAL_SEEDS[0]), "--task-folder", "sim_val", *expert],
        work / "record_val.log")  # fmt: skip
    splits = work / "splits.yaml"
    splits.write_text(f'train: ["sim_pick_place_{variant}"]\nval: ["sim_val"]\n')
    run([sys.executable, "converters/armdog_to_lerobot.py", "--raw-root", str(raw), "--output-root", str(data),
         "--repo-id", REPO_ID, "--splits", str(splits), "--vcodec", "h264", "--preset", "ultrafast",
         *(["--object-in-state"] if object_in_state else [])],
        work / "convert.log")  # fmt: skip
    return data


def fitted_vae(work: Path, data: Path, steps: int, image_size: str) -> Path:
    """The `tiny` VAE fitted for `steps` steps to the training split's frames at `image_size`
    (`decowam-fit-vae`), once per work folder; its fit time counts like the cache's."""
    out = work / "tiny_vae"
    if not (out / "fit_vae.json").is_file():
        height, width = json.loads(image_size)
        run([sys.executable, "-m", "lerobot_decowam.cli.fit_vae", "--dataset-root", str(data), "--repo-id", REPO_ID,
             "--output", str(out), "--image-size", f"{height}x{width}", "--split", "train", "--steps", str(steps)],
            work / "fit_vae.log")  # fmt: skip
    return out


def taken_vae(work: Path, source: Path, fit_vae: int) -> None:
    """`--stage1-from`: with `--fit-vae`, this folder's fitted VAE is the one `source` was trained
    with, copied from `source`'s folder with its fit time (a VAE fitted again would give other
    latents, which the continued run refuses at load); one sentence where they cannot agree."""
    from lerobot_decowam.backbone.frozen_parts import vae_weights_sha256

    config = source / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    vae = Path(json.loads(config.read_text())["policy"].get("vae_model_id", ""))
    if not (vae / "fit_vae.json").is_file():
        if fit_vae:
            raise SystemExit(f"--stage1-from {source} was trained with {vae}, not a fitted VAE; drop --fit-vae.")
        return
    if not fit_vae:
        raise SystemExit(f"--stage1-from {source} was trained with the fitted VAE {vae}; pass --fit-vae.")
    ours = work / "tiny_vae"
    if not ours.is_dir():
        shutil.copytree(vae, ours)
    elif vae_weights_sha256(str(ours)) != vae_weights_sha256(str(vae)):
        raise SystemExit(f"{ours} is not the VAE --stage1-from {source} was trained with ({vae}); remove it.")


def repoint_vae(run: Path, vae: Path) -> None:
    """Point every checkpoint of `run`, copied from another work folder, that was trained with a
    fitted VAE at `vae`, this folder's copy of it (`taken_vae`), whose fit this folder counts: the
    continued run then loads it, and its checkpoints still average as those of one configuration."""
    for model in sorted(run.glob("checkpoints/*/pretrained_model")):
        if model.parent.is_symlink():  # `last`
            continue
        config, train_config = json.loads((model / "config.json").read_text()), model / "train_config.json"
        if not (Path(config.get("vae_model_id", "")) / "fit_vae.json").is_file():
            continue
        (model / "config.json").write_text(json.dumps({**config, "vae_model_id": str(vae)}, indent=4))
        saved = json.loads(train_config.read_text())
        policy = {**saved["policy"], "vae_model_id": str(vae)}
        train_config.write_text(json.dumps({**saved, "policy": policy}, indent=4))


STARTS = ("averages", "resume_from", "backbone")  # the keys of a model spec that name another run


TRAIN_CLI = [sys.executable, "-m", "lerobot.scripts.lerobot_train"]


def resume_command(out: Path, dataset: list[str], cache: Path | None, steps: int | None = None) -> list[str]:
    """`lerobot-train` going on from run `out`'s last checkpoint (optimizer state included) on `dataset`
    (and the latent `cache` where given), to `steps` or to the steps it was started for."""
    config = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    return [*TRAIN_CLI, f"--config_path={config}", "--resume=true", *([f"--steps={steps}"] if steps else []),
            *dataset, *([f"--policy.latent_cache={cache}"] if cache else []), f"--output_dir={out}"]  # fmt: skip


def train(work: Path, data: Path, name: str, cache: Path | None = None) -> float:
    """Train model `name` (skipped if its checkpoint exists, resumed from its last checkpoint if it was
    stopped), a DECOWAM run from `cache` where given; returns the training wall time in seconds."""
    if trained(name) != name:
        return train(work, data, trained(name), cache)
    spec, out = MODELS[name], work / name
    timing = work / f"{name}.train_seconds"
    if is_trained(work, name):
        return float(timing.read_text())
    # The runs this one averages, resumes or starts from, first, also when they were not asked for.
    starts = {key: train(work, data, spec[key], cache) for key in STARTS if key in spec}
    if "averages" in spec:
        from lerobot_decowam.weight_averaging import average_checkpoints, last_checkpoints

        elapsed = starts["averages"]  # seconds to average: its budget is the run's
        sources = last_checkpoints(work / spec["averages"], spec["last"])
        step = sources[-1].parent.name
        average_checkpoints(sources, out / "checkpoints" / step / "pretrained_model")
        (out / "checkpoints" / "last").symlink_to(step)
        timing.write_text(f"{elapsed:.0f}")
        return elapsed
    splits = json.loads((data / "meta" / "armdog" / "splits.json").read_text())["splits"]
    episodes = json.dumps(splits["train"]["episode_indices"]).replace(" ", "")
    dataset = [f"--dataset.root={data}", f"--dataset.episodes={episodes}"]  # a resumed run's too
    common = [f"--dataset.repo_id={REPO_ID}", *dataset, "--dataset.video_backend=pyav", "--policy.device=cpu",
              "--policy.push_to_hub=false", "--num_workers=1", "--wandb.enable=false", f"--log_freq={LOG_FREQ}",
              f"--save_freq={SAVE_FREQ}"]  # fmt: skip
    started = time.perf_counter()
    if "resume_from" in spec or "continues" in spec:
        # The control continues the N-step run itself (optimizer state included) to N+M steps;
        # `--stage1-from` continues another work folder's run to N, with its wall time and logs.
        source = work / spec["resume_from"] if "resume_from" in spec else spec["continues"]
        if not out.exists():
            shutil.copytree(source, out, symlinks=True)
            if "continues" in spec:
                repoint_vae(out, work / "tiny_vae")
        started = time.perf_counter()  # the copy is no training
        log = work / f"{name}.log"
        before = float((source.parent / f"{source.name}.train_seconds").read_text())
        layout = CACHED_LAYOUT_ENV if spec["family"] in DECOWAM_FAMILIES and cache is not None else None
        # On this folder's dataset and cache, which are those the run was trained on unless `--data`
        # names other demonstrations: the continuation then trains on those.
        if reached_step(out) < spec["steps"]:
            run(resume_command(out, dataset, cache if layout else None, spec["steps"]), log, layout)
        else:  # `--stage1-from` a run of these very steps: taken as it is
            log.write_text("")
        if "continues" in spec:  # its curves and step timers count from step 0, as a run of its own would
            log.write_text("".join(path.read_text() for path in run_logs(source)) + log.read_text())
        elapsed = before + time.perf_counter() - started
    else:
        extra = [f"--policy.backbone_path={checkpoint(work, spec['backbone'])}"] if "backbone" in spec else []
        layout = None
        if cache is not None and spec["family"] in DECOWAM_FAMILIES:
            extra += [f"--policy.latent_cache={cache}", *CACHED_LAYOUT_ARGS]
            layout = CACHED_LAYOUT_ENV
        log, before = work / f"{name}.log", 0.0
        if (out / "checkpoints" / "last").is_dir():
            # A run stopped before its end (the benchmark interrupted) goes on from its last checkpoint,
            # optimizer state included, keeping its log and wall time up to that checkpoint.
            # The log is cut there first, so a resumed run stopped again resumes the same way.
            kept, before = log_until_checkpoint(log.read_text(), reached_step(out))
            log.write_text(kept)
            print(f"{name}: resuming from its checkpoint at step {reached_step(out)}", flush=True)
            run(resume_command(out, dataset, cache if layout else None), log, layout, append=True)
        else:
            shutil.rmtree(out, ignore_errors=True)  # stopped before its first checkpoint: nothing to keep
            run([*TRAIN_CLI, *common, *spec["args"], *extra, f"--output_dir={out}"], log, layout)
        elapsed = before + time.perf_counter() - started
    timing.write_text(f"{elapsed:.0f}")
    return elapsed


# The perturbations of Table VII(b), each one more evaluation per model on the same seeds with the
# env's default sizes (`perturbation.PerturbationOptions`): `base` (BDP-SR) pushes the base 10 cm and
# 0.15 rad 0.5 s after the approach, `cube` (AR-SR) takes the cube from the gripper 0.5 s into the
# transport and puts it back 10 cm from its start.
PERTURBATIONS = ("base", "cube")


def eval_folder(work: Path, name: str, perturbation: str = "none") -> Path:
    """Where `name`'s evaluation under `perturbation` (`none` or one of `PERTURBATIONS`) goes."""
    return work / (f"{name}_eval" if perturbation == "none" else f"{name}_eval_{perturbation}")


def perturbed(perturbation: str) -> list[str]:
    return [] if perturbation == "none" else [f"--env.perturbation.kind={perturbation}"]


ENV_OPTIONS: list[str] = []  # `--env` options of every policy's evaluation: the run's `--object-in-state`


def lerobot_eval(
    work: Path, name: str, out: Path, episodes: int, seed: int, task: str, perturbation: str, env: dict | None = None
) -> None:
    """`lerobot-eval` of `name` on `episodes` seeds from `seed`, `EVAL_BATCH` environments at a time, into `out`."""
    policy = MODELS[name].get("policy", {}).items()
    overrides = [f"--policy.{key}={'null' if value is None else value}" for key, value in policy]
    run([sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint(work, name)}",
         "--env.type=armdog_sim", f"--env.task={task}", f"--eval.n_episodes={episodes}",
         f"--eval.batch_size={EVAL_BATCH}", f"--seed={seed}", "--policy.device=cpu", f"--output_dir={out}",
         f"--env.episode_records={out / 'episodes'}", *perturbed(perturbation), *ENV_OPTIONS, *overrides],
        work / f"{out.name}.log", env)  # fmt: skip


def evaluate(
    work: Path, name: str, episodes: int, task: str, perturbation: str = "none", env: dict | None = None
) -> Path:
    out = eval_folder(work, name, perturbation)
    info = out / "eval_info.json"
    if not info.is_file():
        lerobot_eval(work, name, out, episodes, EVAL_SEED, task, perturbation, env)
    if perturbation == "none":
        render_first_success(work, name, task, env)
    return info


def render_first_success(work: Path, name: str, task: str, env: dict | None = None) -> None:
    """When `name`'s first success lies past the episodes `lerobot-eval` rendered, run the batch that
    holds it again into `{name}_eval_rendered`, for its video (`example_videos`).

    The same seeds in the same batch give the same episodes: the simulator is deterministic and the
    policy's sampling noise is drawn per batch from `inference_seed`, so a batch of one would not do.
    Without an `inference_seed` (`fresh_noise`) the rerun draws other noise; either way its own
    outcomes label its videos, so a rerun that diverged is shown as what it did."""
    out = work / f"{name}_eval_rendered"
    if (out / "eval_info.json").is_file():
        return
    info = json.loads((eval_folder(work, name) / "eval_info.json").read_text())
    metrics = [group["metrics"] for group in info["per_task"]]
    successes = [success for group in metrics for success in group["successes"]]
    rendered = sum(len(group.get("video_paths", [])) for group in metrics)  # lerobot-eval renders the first 10
    first = next((index for index, success in enumerate(successes) if success), None)
    if first is None or first < rendered:
        return
    start = first - first % EVAL_BATCH
    lerobot_eval(work, name, out, EVAL_BATCH, EVAL_SEED + start, task, "none", env)


def evaluate_expert(work: Path, episodes: int, task: str, perturbation: str = "none", env: dict | None = None) -> Path:
    """The replanning expert on the same seeds (`expert_eval`): the ceiling row."""
    out = eval_folder(work, "expert", perturbation)
    info = out / "eval_info.json"
    if not info.is_file():
        command = [sys.executable, "-m", "lerobot_decowam.sim.legged.expert_eval", f"--output={out}",
                   f"--episodes={episodes}", f"--seed={EVAL_SEED}", f"--env.task={task}",
                   *perturbed(perturbation)]  # fmt: skip
        run(command, work / f"{out.name}.log", env)
    return info


def evaluate_all(work: Path, names: list[str], episodes: int, task: str, kinds: list[str], workers: int = 1) -> None:
    """Every evaluation of `names` and of the expert under each perturbation of `kinds`, `workers` at a time."""
    env = PARALLEL_EVAL_ENV if workers > 1 else None
    with ThreadPoolExecutor(max_workers=workers) as pool:
        jobs = [pool.submit(evaluate, work, name, episodes, task, kind, env) for kind in kinds for name in names]
        jobs += [pool.submit(evaluate_expert, work, episodes, task, kind, env) for kind in kinds]
        for job in jobs:
            job.result()


def perturbation_list(text: str) -> list[str]:
    kinds = [kind for kind in text.split(",") if kind]
    if unknown := sorted(set(kinds) - set(PERTURBATIONS)):
        raise argparse.ArgumentTypeError(f"unknown perturbations {unknown}; expected some of {PERTURBATIONS}")
    return kinds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from lerobot_decowam.sim.legged.env_config import TASKS

    parser.add_argument("--task", default="PickPlaceShort-v0", choices=tuple(TASKS), help="armdog_sim task")
    parser.add_argument("--models", default="decowam,act,diffusion", help="comma-separated model families or names")
    parser.add_argument(
        "--work", type=Path, default=None, help="default: outputs/bench/<task>, <task>_<demonstrations> for others"
    )
    parser.add_argument(
        "--schedule", choices=SCHEDULES, default="constant", help="DECOWAM's learning rate (see decowam_models)"
    )
    parser.add_argument("--episodes", type=int, default=50, help="closed-loop episodes per model")
    parser.add_argument("--demos", type=int, default=DEMOS, help="training demonstrations to record")
    parser.add_argument(
        "--eval-workers", type=int, default=1, metavar="N",
        help="evaluations run side by side, one intra-op thread each (at most one a core)",
    )  # fmt: skip
    parser.add_argument(
        "--demonstrations", choices=tuple(DEMONSTRATIONS), default="clean", help="see RECOVERY, PUSHED and DOCK_ERROR"
    )
    parser.add_argument(
        "--perturbations", type=perturbation_list, default=list(PERTURBATIONS),
        help=f"comma-separated perturbed evaluations per model for Table VII(b), of {PERTURBATIONS}; '' for none",
    )  # fmt: skip
    parser.add_argument(
        "--latent-cache", action=argparse.BooleanOptionalAction, default=True,
        help="train DECOWAM from the dataset's VAE latents, encoded once (see latent_cache)",
    )  # fmt: skip
    parser.add_argument(
        "--set", dest="fields", action="append", default=[], type=field_option, metavar="FIELD=VALUE",
        help=f"a DECOWAM policy field for every DECOWAM run and its latent cache, of the recipe's {RECIPE}",
    )  # fmt: skip
    parser.add_argument("--stage1-steps", type=int, default=STAGE1_STEPS, help="N: Stage 1's steps")
    parser.add_argument("--stage2-steps", type=int, default=STAGE2_STEPS, help="M: Stage 2's and the control's")
    parser.add_argument(
        "--data", type=Path, default=None, help="the dataset of another work folder (its data/) instead of recording"
    )
    parser.add_argument(
        "--fit-vae", type=int, default=0, metavar="STEPS",
        help="train DECOWAM with the tiny VAE fitted to the training frames for STEPS steps (0: the seeded random one)",
    )  # fmt: skip
    parser.add_argument(
        "--peer-steps", action="append", default=[], type=field_option, metavar="MODEL=STEPS",
        help="ACT's or Diffusion Policy's training steps instead of its default (act=1000: a DECOWAM run's budget)",
    )  # fmt: skip
    parser.add_argument(
        "--stage1-from", type=Path, default=None, metavar="RUN",
        help="continue RUN, another work folder's finished DECOWAM run (its optimizer state, wall time, logs and "
        "fitted VAE), to --stage1-steps as this folder's Stage 1 instead of training it from scratch (as it is, "
        "at its own steps)",
    )  # fmt: skip
    parser.add_argument(
        "--object-in-state", action="store_true",
        help="every model sees the cube's position in the base frame in its state (a privileged diagnostic)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.eval_workers < 1:
        parser.error(f"--eval-workers must be at least 1, got {args.eval_workers}.")
    for peer, steps in args.peer_steps:
        if peer not in ("act", "diffusion") or not steps.isdigit():
            parser.error(f"--peer-steps takes act=STEPS or diffusion=STEPS, got {peer}={steps}.")
        spec = MODELS[peer]
        spec["args"] = [*(arg for arg in spec["args"] if not arg.startswith("--steps=")), f"--steps={steps}"]
    # Which demonstrations the continued Stage 1 saw, from its work folder's name (None: not one of ours).
    stage1_on = work_demonstrations(args.stage1_from.resolve().parent, args.task) if args.stage1_from else None
    label = recipe_label(
        args.demonstrations, args.schedule, dict(args.fields), args.stage1_steps, args.stage2_steps, args.fit_vae,
        args.demos, args.object_in_state, stage1_on,
    )  # fmt: skip
    ENV_OPTIONS.extend(["--env.object_in_state=true"] if args.object_in_state else [])
    section, _ = run_label(args.task, label)
    # Every command runs from the repository root, so paths given relative to the caller's folder are resolved here.
    args.work = args.work.resolve() if args.work else REPO / "outputs" / "bench" / section.replace(":", "_")
    args.data = args.data.resolve() if args.data else None
    continued = continued_run(args.stage1_from.resolve(), args.stage1_steps) if args.stage1_from else None
    wanted = set(args.models.split(","))
    # The DECOWAM models of these steps (which runs save enough checkpoints to average), in MODELS' order.
    peers = {name: spec for name, spec in MODELS.items() if spec["family"] not in DECOWAM_MODEL_FAMILIES}
    MODELS.clear()
    MODELS.update({**decowam_models(args.schedule, RECIPE, args.stage1_steps, args.stage2_steps), **peers})
    names = [name for name, spec in MODELS.items() if spec["family"] in wanted or name in wanted]
    if not names:
        parser.error(f"--models must name some of {sorted({s['family'] for s in MODELS.values()} | set(MODELS))}")
    args.work.mkdir(parents=True, exist_ok=True)
    data = record(
        args.work, TASKS[args.task], args.demos, DEMONSTRATIONS[args.demonstrations], args.data, args.object_in_state
    )
    fields = {**RECIPE, **dict(args.fields)}
    if continued:
        taken_vae(args.work, continued["continues"], args.fit_vae)
    if args.fit_vae:
        vae = fitted_vae(args.work, data, args.fit_vae, fields["image_size"])
        fields.update(vae_kind="pretrained", vae_model_id=str(vae))
    MODELS.update(decowam_models(args.schedule, fields, args.stage1_steps, args.stage2_steps))
    if continued:
        MODELS["decowam_stage1"] = continued
    untrained = [run_of(name) for name in names if not is_trained(args.work, name)]
    decowam = any(MODELS[name]["family"] in DECOWAM_FAMILIES for name in untrained)
    cache = latent_cache(args.work, data, REPO_ID, fields)[0] if args.latent_cache and decowam else None
    seconds = {name: train(args.work, data, name, cache) for name in names}
    evaluate_all(args.work, names, args.episodes, args.task, ["none", *args.perturbations], args.eval_workers)
    # The tables cover every model this work folder has finished, so one family can be rerun alone.
    done = [name for name in MODELS if (args.work / f"{name}_eval" / "eval_info.json").is_file()]
    saved = args.work / "learning_curves.json"
    curves: dict[str, dict] = json.loads(saved.read_text()) if saved.is_file() else {}
    for name in done:  # MODELS lists every run after the one it starts from
        if name in names or "a_mse_executed" not in curves.get(name, {}):
            curves[name] = learning_curves(args.work, data, name, curves)
    saved.write_text(json.dumps(curves, indent=1))
    for name in done:
        plot_curves(args.work, name, curves[name])
        if "evaluates" not in MODELS[name]:  # a sampling variant's checkpoint is its model's
            curves[name]["start_gains"] = start_gains(args.work, data, name)
    progress = [sys.executable, "-m", "lerobot_decowam.sim.legged.progress", "--output", str(args.work)]
    evals = [
        f"--eval={label}={info}"
        for name, label in [*((name, name) for name in done), ("expert", EXPERT)]
        for kind in ("none", *PERTURBATIONS)
        if (info := eval_folder(args.work, name, kind) / "eval_info.json").is_file()
    ]
    run([*progress, *evals], args.work / "progress.log")
    timing = args.work / "train_seconds.json"
    timing.write_text(json.dumps({**(json.loads(timing.read_text()) if timing.is_file() else {}), **seconds}, indent=1))
    print("\n".join(update_benchmarks_md(args.work, done, curves, args.task, label)))


if __name__ == "__main__":
    main()
