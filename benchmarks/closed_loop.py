"""The closed-loop benchmark on the simulated legged manipulator (`make bench`; hours on a 2-core CPU).

    python benchmarks/closed_loop.py [--task PickPlaceShort-v0] [--models decowam,act,diffusion]
        [--work outputs/bench/TASK] [--episodes 50] [--demos 80]
        [--demonstrations clean|recovery|pushed|dock_error|pushed_dock_error|pushed_docked|pushed_no_pauses|
         pushed_coordinated]
        [--schedule constant|cosine] [--perturbations base,cube] [--no-latent-cache]
        [--stage1-steps 3000] [--stage2-steps 1000] [--set FIELD=VALUE ...] [--fit-vae STEPS] [--data DIR]
        [--peer-steps act=STEPS] [--peer-steps diffusion=STEPS]

1. records expert demonstrations of `--task` (`--demos` training seeds from 100 around the held-out
   replay seeds 200-203) and converts them with the ARMDOG converter;
2. trains every model with `lerobot-train` (`MODELS`: DECOWAM Stage 1 for N steps, Stage 1 resumed
   to N+M steps as the control for the extra training, Stage 2 from the N-step checkpoint for M
   steps; LeRobot's ACT and Diffusion Policy without ImageNet weights), DECOWAM from the
   dataset's VAE latents, encoded once (`latent_cache`; `--no-latent-cache` decodes and encodes
   every sample's clip instead, as the runs before it did);
3. evaluates each with `lerobot-eval` on `--episodes` seeds from 1000 on, which no demonstration
   uses, then again on the same seeds under each of `--perturbations` (`PERTURBATIONS`: the base
   pushed, the cube taken), as the privileged expert is, replays every saved checkpoint on the
   held-out split, and checks with `decowam-start-commands` whether each final checkpoint's first
   base commands follow its cameras (the table's start gain);
4. writes `stage_progress.*` (cumulative stage progress per model), `measures.*` (the paper's
   Table VII from the env's episode records: success, mean completion time, BD-SR, WBCM-SR,
   BDP-SR, AR-SR) and `train_seconds.json` into `--work`, and the task's section of BENCHMARKS.md.

A step whose output already exists is skipped, so an interrupted run continues where it stopped,
and `--models decowam` runs one family alone (about two hours); `--models` also takes model names
(`decowam_stage1`). `--demonstrations recovery` records `RECOVERY` demonstrations instead: half
of them have the cube taken from the gripper just after the lift, so the expert's new attempt
is recorded, and every command is executed with small arm noise (`record --command-noise`);
`--demonstrations pushed` records `PUSHED`: half of them have the base pushed off its way to the
docking pose, and the expert drives back; `dock_error` has the expert dock off its docking pose
in half of them and grasp from there (`record --dock-error`), `pushed_dock_error` both;
`pushed_docked` pushes every base once, half on the way to the dock as `pushed` does and half
just after docking, where the expert's arm makes up for the push; `pushed_no_pauses` is `pushed`
without the expert's pauses (`record --no-pauses`), and `pushed_coordinated` that with the arm
descending while the base docks (`record --reach-within 0.03`).
`--schedule cosine` decays DECOWAM's learning rate over each run. `--models decowam_sampling`
evaluates and replays the DECOWAM checkpoints again with deterministic sampling
(`--policy.action_noise_scale=0`, `decowam_stage1_noise0`), replanning every 4, 16 or 24 actions
(`--policy.n_action_steps=4`, `decowam_stage1_replan4`; `replan16`, `replan24`) or only after the whole chunk
(`--policy.n_action_steps=48`, `open_loop`), fresh sampling noise for every chunk
(`--policy.inference_seed=null`, `decowam_stage1_fresh_noise`) or 20 denoising steps instead of
10 (`--policy.num_inference_steps=20`, `denoise20`), without training; the control's
and Stage 2's checkpoints likewise (`decowam_stage1_control_open_loop`). `--models decowam_averaged`
evaluates the mean weights of the last 4 checkpoints of each run of at least 4000 steps (`decowam_stage1_control_mean4`,
`decowam-average-checkpoints`), a checkpoint at the run's steps, and Stage 2 on the averaged
N-step backbone (`decowam_stage2_from_mean4`, against `decowam_stage1_control_mean4`). Each set of
demonstrations and schedule has its own BENCHMARKS.md section, and so has each change of the
recipe: `--stage1-steps`/`--stage2-steps` (N and M) or `--set FIELD=VALUE` (a DECOWAM policy
field, e.g. `--set 'image_size=[96,256]'`; its own latent cache) or `--fit-vae STEPS` (the
`tiny` VAE fitted to the training frames, `decowam-fit-vae`). `--data` trains on the
dataset another work folder recorded, so a change of the recipe compares on the same
demonstrations without recording them again. `--peer-steps act=1000` trains ACT (or Diffusion
Policy) for other steps than its default, to match the wall-clock budget of a DECOWAM run.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import FIGURES, FIGURES_LINK, REPO, example_videos, publish, replace_section, run  # noqa: E402

REPO_ID = "local/armdog_sim_bench"
TRAIN_SEED = 100
VAL_SEEDS = (200, 4)
EVAL_SEED = 1000
DEMOS = 80  # training demonstrations recorded by default

# The CPU recipe (see BENCHMARKS.md): each camera at 64x64, replanning every 8 actions (0.53 s).
# `--set FIELD=VALUE` changes a field for every DECOWAM run and its latent cache.
RECIPE = {"preset": "tiny", "image_size": "[64,128]", "n_action_steps": "8", "optimizer_lr": "3e-4"}
STAGE1_STEPS, STAGE2_STEPS = 3000, 1000


def decowam_args(fields: dict[str, str]) -> list[str]:
    """`lerobot-train` arguments of a DECOWAM run with policy `fields`."""
    return ["--policy.type=decowam", *(f"--policy.{key}={value}" for key, value in fields.items()), "--batch_size=8"]


# Demonstrations that show recovery: a lost grasp (the cube taken from the gripper 0.3 s after it
# was lifted and put back 5 cm away) followed by the expert's new attempt, and arm noise of 0.01
# rad, which the expert still completes at its first attempt (8 of 8) where base noise of
# 0.05 m/s makes it fail (1 of 8).
RECOVERY = ["--perturbation", "kind=cube,stage=grasp,delay_s=0.3,distance=0.05", "--perturbed-fraction", "0.5",
            "--command-noise", "arm=0.01,correlation_s=0.5"]  # fmt: skip
# Demonstrations that show the base coming back to its docking pose: in a seeded half of them the
# base is pushed 5 cm in a seeded direction and turned 0.04 rad, 0.5 s after the cube entered its
# reach region, and the expert drives back. The size is that of the docking errors the models make
# (they stop 3-5 cm closer than the expert and up to 0.04 rad off); the expert completes 8 of 8.
PUSH = "kind=base,stage=approach,delay_s=0.5,distance=0.05,yaw=0.04,duration_s=0.4"
PUSHED = ["--perturbation", PUSH, "--perturbed-fraction", "0.5"]
# Demonstrations that show the arm making up for a docking error it can see: every episode is pushed
# once, a seeded half of them as in PUSHED and the others right after the base docked (1.2 s after the
# cube entered its reach region, when the expert docks on the near and short variants), 4 cm in a
# seeded direction and 0.04 rad over 0.3 s while the arm moves to hover. The expert does not re-dock
# during the grasp: it solves the descent from the base pose it then has (seeds 100-139: 40 of 40
# completed, 38 at the first attempt).
PUSH_DOCKED = "kind=base,stage=approach,delay_s=1.2,distance=0.04,yaw=0.04,duration_s=0.3"
PUSHED_TWICE = ["--perturbation", PUSH, "--perturbation", PUSH_DOCKED, "--perturbed-fraction", "1.0"]
# Demonstrations that grasp from an imperfect dock: in a seeded half of them the expert docks up to
# 2 cm ahead or behind, 3 cm to the side and 0.04 rad off its docking pose (the models' docking
# errors) and its arm makes up for it; the expert completes 8 of 8 alone and 40 of 40 with the
# pushes, each at its first attempt.
DOCK_ERROR = ["--dock-error", "ahead=0.02,side=0.03,yaw=0.04,fraction=0.5"]
# The pushed demonstrations again without the expert's pauses (`record --no-pauses`): after docking
# the arm descends at once, and the gripper lifts as soon as it has closed. A policy that sees one
# frame cannot tell how long a pause has lasted; the models stalled where the expert pauses.
PUSHED_NO_PAUSES = [*PUSHED, "--no-pauses"]
# The same with the arm descending while the base docks (`record --reach-within 0.03`). Without it the
# expert hovers over the cube while its base creeps the last 3 cm (about 0.7 s), and the no-pause
# models docked and then hovered: one frame does not show whether the base has docked.
PUSHED_COORDINATED = [*PUSHED_NO_PAUSES, "--reach-within", "0.03"]
DEMONSTRATIONS = {
    "clean": [],
    "recovery": RECOVERY,
    "pushed": PUSHED,
    "dock_error": DOCK_ERROR,
    "pushed_dock_error": [*PUSHED, *DOCK_ERROR],
    "pushed_docked": PUSHED_TWICE,
    "pushed_no_pauses": PUSHED_NO_PAUSES,
    "pushed_coordinated": PUSHED_COORDINATED,
}
# The options that change the expert itself, with their number of values: the held-out split is
# recorded with them too, unperturbed.
EXPERT_OPTIONS = {"--no-pauses": 0, "--reach-within": 1}


def expert_options(options: list[str]) -> list[str]:
    """The expert's own options of `options` (`EXPERT_OPTIONS`), with their values."""
    kept, i = [], 0
    while i < len(options):
        width = EXPERT_OPTIONS.get(options[i])
        kept += options[i : i + 1 + width] if width is not None else []
        i += 1 + (width or 0)
    return kept


# Inference settings a trained DECOWAM is evaluated with again: deterministic sampling from the mean
# noise, replanning every 4 actions (0.27 s), 16, 24 or 48 (the whole 3.2 s chunk) instead of 8,
# and fresh noise for every chunk. With FastWAM's fixed `inference_seed` every chunk starts from the
# same noise, so a policy whose observation stops changing repeats the same chunk. A policy unsure
# when the next phase starts predicts it a little later in every chunk; replanning often then never
# reaches it, and executing more of each chunk commits to it.
SAMPLING_VARIANTS = {
    "noise0": {"action_noise_scale": 0.0},
    "replan4": {"n_action_steps": 4},
    "replan16": {"n_action_steps": 16},
    "replan24": {"n_action_steps": 24},
    "open_loop": {"n_action_steps": 48},
    "fresh_noise": {"inference_seed": None},
    "denoise20": {"num_inference_steps": 20},
}


DECOWAM_FAMILIES = ("decowam", "decowam_averaged")  # the families whose runs train from the latent cache
DECOWAM_MODEL_FAMILIES = (*DECOWAM_FAMILIES, "decowam_sampling")  # every family `decowam_models` returns
SAVE_FREQ = 1000  # steps between the checkpoints every run saves
AVERAGED = 4  # checkpoints a weight average takes: a run's last 4000 steps


def decowam_models(
    schedule: str, fields: dict[str, str] = RECIPE, stage1_steps: int = STAGE1_STEPS, stage2_steps: int = STAGE2_STEPS
) -> dict[str, dict]:
    """DECOWAM's three runs: Stage 1 for N steps, its control for N+M, Stage 2 from the N-step checkpoint.

    `constant` keeps FastWAM's constant learning rate, so the control resumes the N-step run itself
    (optimizer state included). `cosine` decays every run's rate to `scheduler_decay_lr` (3e-6, 1%)
    over its own steps; the control is then a run of N+M steps, since a resumed run would continue
    at the decayed floor.
    """

    def decay(steps: int) -> list[str]:
        return [f"--policy.scheduler_decay_steps={steps}"] if schedule == "cosine" else []

    decowam = decowam_args(fields)
    stage1 = [*decowam, f"--steps={stage1_steps}", *decay(stage1_steps)]
    control_steps = stage1_steps + stage2_steps
    if schedule == "cosine":
        control = {"family": "decowam", "args": [*decowam, f"--steps={control_steps}", *decay(control_steps)]}
    else:
        control = {"family": "decowam", "resume_from": "decowam_stage1", "steps": control_steps}
    stage2 = [*decowam, "--policy.stage=2", f"--steps={stage2_steps}", *decay(stage2_steps)]
    # Weight averages: the mean of a run's last `AVERAGED` checkpoints (`decowam-average-checkpoints`),
    # a checkpoint of its own at the run's steps and budget, with no training of its own; for the
    # runs that save that many (Stage 2 saves only its own M steps).
    runs = {"decowam_stage1": stage1_steps, "decowam_stage1_control": control_steps, "decowam_stage2": stage2_steps}
    averaged: dict[str, dict] = {
        f"{base}_mean{AVERAGED}": {"family": "decowam_averaged", "averages": base, "last": AVERAGED}
        for base, steps in runs.items()
        if steps >= AVERAGED * SAVE_FREQ
    }
    if f"decowam_stage1_mean{AVERAGED}" in averaged:
        # Stage 2 on the averaged N-step backbone; its control is the averaged N+M run
        # (`decowam_stage1_control_mean4`), so both sides pick their checkpoint the same way.
        averaged[f"decowam_stage2_from_mean{AVERAGED}"] = {
            "family": "decowam_averaged",
            "args": stage2,
            "backbone": f"decowam_stage1_mean{AVERAGED}",
        }
    return {
        "decowam_stage1": {"family": "decowam", "args": stage1},
        "decowam_stage1_control": control,
        "decowam_stage2": {"family": "decowam", "args": stage2, "backbone": "decowam_stage1"},
        # Sampling variants: a trained model's checkpoint evaluated and replayed with other inference
        # settings, no training of their own (`evaluates`); not in any family `make bench` runs.
        **{
            f"{base}_{variant}": {"family": "decowam_sampling", "evaluates": base, "policy": policy}
            for base in ("decowam_stage1", "decowam_stage1_control", "decowam_stage2")
            for variant, policy in SAMPLING_VARIANTS.items()
        },
        **averaged,
    }


SCHEDULES = ("constant", "cosine")
MODELS = {
    **decowam_models("constant"),
    "act": {
        "family": "act",
        # ACT's 1e-5 assumes ImageNet weights and 100k steps; its from-scratch ResNet needs 1e-4 here.
        # Steps: about the training time of Stage 1 plus Stage 2 (34 min at 1.0 s per step here).
        "args": ["--policy.type=act", "--policy.pretrained_backbone_weights=null", "--policy.n_action_steps=8",
                 "--policy.chunk_size=48", "--policy.optimizer_lr=1e-4", "--policy.optimizer_lr_backbone=1e-4",
                 "--batch_size=8", "--steps=2000"],
    },
    "diffusion": {
        "family": "diffusion",
        # A CPU-sized U-Net (41M parameters in all instead of 263M) sampled with 10 DDIM steps,
        # replanning every 8 actions like the others; 2600 steps at 0.78 s are the same budget.
        "args": ["--policy.type=diffusion", "--policy.pretrained_backbone_weights=null", "--policy.horizon=16",
                 "--policy.n_action_steps=8", "--policy.down_dims=[128,256,512]",
                 "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10", "--batch_size=8",
                 "--steps=2600"],
    },
}  # fmt: skip


def train_seed_ranges(demos: int) -> list[tuple[int, int]]:
    """(first seed, count) of each run of `demos` training seeds from `TRAIN_SEED` on, which skip the
    held-out split's seeds (`VAL_SEEDS`) and must stay below the evaluation's (`EVAL_SEED`)."""
    if demos < 1:
        raise SystemExit(f"--demos must be at least 1, got {demos}.")
    start, count = VAL_SEEDS
    before = min(demos, max(start - TRAIN_SEED, 0))
    ranges = [(TRAIN_SEED, before)] if before else []
    if demos > before:
        ranges.append((start + count, demos - before))
    last = ranges[-1][0] + ranges[-1][1] - 1
    if last >= EVAL_SEED:
        raise SystemExit(f"--demos {demos} would record seeds up to {last}, into the evaluation's from {EVAL_SEED}.")
    return ranges


def record(work: Path, variant: str, demos: int, options: list[str], data: Path | None = None) -> Path:
    """The converted demonstrations in `work/data`, recorded unless there; `data`, a dataset this
    benchmark recorded for another work folder, is used instead where given."""
    if data is not None:
        if not (data / "meta" / "armdog" / "splits.json").is_file():
            raise SystemExit(f"--data {data} is not a dataset recorded by this benchmark (no meta/armdog/splits.json).")
        return data
    data = work / "data"
    if (data / "meta" / "info.json").is_file():
        return data
    raw = work / "raw"
    python = [sys.executable, "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(raw), "--variant", variant]
    # Each range of seeds is one recording process; more than one run side by side, one a core.
    with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        recordings = [
            pool.submit(run, [*python, "--episodes", str(count), "--seed", str(start), *options],
                        work / ("record_train.log" if i == 0 else f"record_train_{i}.log"))
            for i, (start, count) in enumerate(train_seed_ranges(demos))
        ]  # fmt: skip
        for recording in recordings:
            recording.result()
    # The held-out split is unperturbed, but shows the same expert: without pauses where the demonstrations are.
    expert = expert_options(options)
    run([*python, "--episodes", str(VAL_SEEDS[1]), "--seed", str(VAL_SEEDS[0]), "--task-folder", "sim_val", *expert],
        work / "record_val.log")  # fmt: skip
    splits = work / "splits.yaml"
    splits.write_text(f'train: ["sim_pick_place_{variant}"]\nval: ["sim_val"]\n')
    run([sys.executable, "converters/armdog_to_lerobot.py", "--raw-root", str(raw), "--output-root", str(data),
         "--repo-id", REPO_ID, "--splits", str(splits), "--vcodec", "h264", "--preset", "ultrafast"],
        work / "convert.log")  # fmt: skip
    return data


# The VAE is frozen in every DECOWAM run, so the latents of each clip are the same in every epoch and
# every run: `decowam-cache-latents` encodes them once per dataset and the DECOWAM runs train from them
# (`--policy.latent_cache`), the same loss at several times the steps per second (BENCHMARKS.md). Its
# build time counts once in the budget of each DECOWAM model trained from it.


def latent_cache(work: Path, data: Path, fields: dict[str, str]) -> Path:
    """The latent cache of `data` for DECOWAM runs with policy `fields`, built once per work folder
    (`latent_cache.json`); a cache of the same latents already in `data` is reused, with the build
    time it took then."""
    from lerobot_decowam.backbone.latent_cache import build_seconds

    saved = work / "latent_cache.json"
    if saved.is_file() and Path(json.loads(saved.read_text())["path"]).is_file():
        return Path(json.loads(saved.read_text())["path"])
    log = work / "latent_cache.log"
    started = time.perf_counter()
    sets = [option for key, value in fields.items() for option in ("--set", f"{key}={value}")]
    run([sys.executable, "-m", "lerobot_decowam.cli.cache_latents", "--dataset-root", str(data),
         "--repo-id", REPO_ID, *sets], log)  # fmt: skip
    path = Path(log.read_text().strip().rsplit("--policy.latent_cache=", 1)[-1])
    seconds = build_seconds(path)  # that of the build, where the cache existed already
    seconds = round(time.perf_counter() - started) if seconds is None else seconds
    saved.write_text(json.dumps({"path": str(path), "seconds": seconds}))
    return path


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


def cache_seconds(work: Path, name: str) -> float:
    """What `name` was trained from costs once: the latent cache's build time if it used the
    cache, and the VAE's fit time if it used the work folder's fitted VAE; else 0."""
    config = checkpoint(work, name) / "train_config.json"
    if not config.is_file():
        return 0.0
    policy = json.loads(config.read_text())["policy"]
    seconds = 0.0
    if policy.get("latent_cache") and (saved := work / "latent_cache.json").is_file():
        seconds += float(json.loads(saved.read_text())["seconds"])
    if policy.get("vae_model_id") == str(work / "tiny_vae"):
        seconds += float(json.loads((work / "tiny_vae" / "fit_vae.json").read_text())["seconds"])
    return seconds


def trained(name: str) -> str:
    """The model whose training run `name` is: itself, or the one a sampling variant evaluates."""
    return MODELS[name].get("evaluates", name)


def run_of(name: str) -> str:
    """The training run whose steps `name`'s checkpoint holds: that of its model, or the run it averages."""
    return MODELS[trained(name)].get("averages", trained(name))


def checkpoint(work: Path, name: str) -> Path:
    return work / trained(name) / "checkpoints" / "last" / "pretrained_model"


def start_step(work: Path, name: str) -> int:
    """The training steps `name` starts from: those of the run it resumes or of its backbone, else 0."""
    spec = MODELS[trained(name)]
    start = spec.get("resume_from") or spec.get("backbone")
    return 0 if start is None else int(json.loads((checkpoint(work, start) / "train_config.json").read_text())["steps"])


def is_trained(work: Path, name: str) -> bool:
    """Whether the training run of `name` finished: its checkpoint and its wall time are saved."""
    return checkpoint(work, name).is_dir() and (work / f"{trained(name)}.train_seconds").is_file()


def train(work: Path, data: Path, name: str, cache: Path | None = None) -> float:
    """Train model `name` (skipped if its checkpoint exists), a DECOWAM run from `cache` where given;
    returns the training wall time in seconds."""
    if trained(name) != name:
        return train(work, data, trained(name), cache)
    spec, out = MODELS[name], work / name
    timing = work / f"{name}.train_seconds"
    if is_trained(work, name):
        return float(timing.read_text())
    if "averages" in spec:
        from lerobot_decowam.weight_averaging import average_checkpoints, last_checkpoints

        elapsed = train(work, data, spec["averages"], cache)  # seconds to average: its budget is the run's
        sources = last_checkpoints(work / spec["averages"], spec["last"])
        step = sources[-1].parent.name
        average_checkpoints(sources, out / "checkpoints" / step / "pretrained_model")
        (out / "checkpoints" / "last").symlink_to(step)
        timing.write_text(f"{elapsed:.0f}")
        return elapsed
    splits = json.loads((data / "meta" / "armdog" / "splits.json").read_text())["splits"]
    episodes = json.dumps(splits["train"]["episode_indices"]).replace(" ", "")
    common = [f"--dataset.repo_id={REPO_ID}", f"--dataset.root={data}", "--dataset.video_backend=pyav",
              f"--dataset.episodes={episodes}", "--policy.device=cpu", "--policy.push_to_hub=false",
              "--num_workers=1", "--wandb.enable=false", f"--log_freq={LOG_FREQ}",
              f"--save_freq={SAVE_FREQ}"]  # fmt: skip
    train_cli = [sys.executable, "-m", "lerobot.scripts.lerobot_train"]
    started = time.perf_counter()
    if "resume_from" in spec:
        # The control continues the N-step run itself (optimizer state included) to N+M steps.
        source = work / spec["resume_from"]
        if not out.exists():
            shutil.copytree(source, out, symlinks=True)
        config = out / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
        run([*train_cli, f"--config_path={config}", "--resume=true", f"--steps={spec['steps']}",
             f"--output_dir={out}"], work / f"{name}.log")  # fmt: skip
        elapsed = float((work / f"{spec['resume_from']}.train_seconds").read_text())
        elapsed += time.perf_counter() - started
    else:
        extra = [f"--policy.backbone_path={checkpoint(work, spec['backbone'])}"] if "backbone" in spec else []
        if cache is not None and spec["family"] in DECOWAM_FAMILIES:
            extra.append(f"--policy.latent_cache={cache}")
        run([*train_cli, *common, *spec["args"], *extra, f"--output_dir={out}"], work / f"{name}.log")
        elapsed = time.perf_counter() - started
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


EVAL_BATCH = 2


def lerobot_eval(work: Path, name: str, out: Path, episodes: int, seed: int, task: str, perturbation: str) -> None:
    """`lerobot-eval` of `name` on `episodes` seeds from `seed`, `EVAL_BATCH` environments at a time, into `out`."""
    policy = MODELS[name].get("policy", {}).items()
    overrides = [f"--policy.{key}={'null' if value is None else value}" for key, value in policy]
    run([sys.executable, "-m", "lerobot.scripts.lerobot_eval", f"--policy.path={checkpoint(work, name)}",
         "--env.type=armdog_sim", f"--env.task={task}", f"--eval.n_episodes={episodes}",
         f"--eval.batch_size={EVAL_BATCH}", f"--seed={seed}", "--policy.device=cpu", f"--output_dir={out}",
         f"--env.episode_records={out / 'episodes'}", *perturbed(perturbation), *overrides],
        work / f"{out.name}.log")  # fmt: skip


def evaluate(work: Path, name: str, episodes: int, task: str, perturbation: str = "none") -> Path:
    out = eval_folder(work, name, perturbation)
    info = out / "eval_info.json"
    if not info.is_file():
        lerobot_eval(work, name, out, episodes, EVAL_SEED, task, perturbation)
    if perturbation == "none":
        render_first_success(work, name, task)
    return info


def render_first_success(work: Path, name: str, task: str) -> None:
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
    lerobot_eval(work, name, out, EVAL_BATCH, EVAL_SEED + start, task, "none")


EXPERT = "privileged expert"


def evaluate_expert(work: Path, episodes: int, task: str, perturbation: str = "none") -> Path:
    """The replanning expert on the same seeds (`expert_eval`): the ceiling row."""
    out = eval_folder(work, "expert", perturbation)
    info = out / "eval_info.json"
    if not info.is_file():
        command = [sys.executable, "-m", "lerobot_decowam.sim.legged.expert_eval", f"--output={out}",
                   f"--episodes={episodes}", f"--seed={EVAL_SEED}", f"--env.task={task}",
                   *perturbed(perturbation)]  # fmt: skip
        run(command, work / f"{out.name}.log")
    return info


LOG_FIELD = re.compile(r"(\w+):(-?[\d.]+(?:e[-+]?\d+)?)")


LOG_FREQ = 100


def logged_intervals(work: Path, name: str) -> list[tuple[int, dict[str, float]]]:
    """(step, fields) of every interval `lerobot-train` logged for `name`.

    LeRobot prints steps rounded (`step:1K`), so a line's step is counted from the log frequency,
    after the Stage-1 steps a resumed or Stage-2 model starts from.
    """
    name = trained(name)
    step = start_step(work, name)
    intervals = []
    for line in (work / f"{name}.log").read_text().replace("\r", "\n").splitlines():
        fields = dict(LOG_FIELD.findall(line))
        if "updt_s" in fields and "loss" in fields:
            step += LOG_FREQ
            intervals.append((step, {key: float(value) for key, value in fields.items() if key != "step"}))
    return intervals


def logged_losses(work: Path, name: str) -> dict[str, list[tuple[int, float]]]:
    """Every loss term `lerobot-train` logged for `name`, as (step, value) pairs."""
    losses: dict[str, list[tuple[int, float]]] = {}
    for step, fields in logged_intervals(work, name):
        for key, value in fields.items():
            if key.startswith(("loss", "q_", "ba_")) or key.endswith("_loss"):  # DECOWAM's terms, ACT's
                losses.setdefault(key, []).append((step, value))
    return losses


def step_seconds(work: Path, name: str) -> float:
    """Training time from LeRobot's own step timers: the steps times the median `updt_s + data_s`.

    Unlike the wall time it leaves out start-up, checkpoint saving, and intervals slowed by other
    work on the machine; a resumed run adds the time of the run it continues and a Stage-2 run
    that of its backbone, so every model's figure is its whole training budget.
    """
    name = trained(name)
    if "averages" in MODELS[name]:
        return step_seconds(work, MODELS[name]["averages"])
    intervals = logged_intervals(work, name)
    median = statistics.median(f["updt_s"] + f["data_s"] for _, f in intervals)
    before = MODELS[name].get("resume_from") or MODELS[name].get("backbone")
    return LOG_FREQ * len(intervals) * median + (step_seconds(work, before) if before else cache_seconds(work, name))


EXECUTED = 8  # the actions every model executes of a chunk before it replans (`n_action_steps`)
REPLAY_SAMPLES = 32
START_CHANNELS = ("base_vx", "base_vy", "base_wz")  # the table's start-gain column, in this order


def replay_curve(work: Path, data: Path, name: str) -> dict[str, list]:
    """Held-out replay A-MSE of every saved checkpoint of `name`, against total training steps.

    `a_mse` scores the whole predicted chunk (48 actions for DECOWAM and ACT at the recipe, 8 for Diffusion
    Policy, which returns only those it executes), `a_mse_executed` the first `EXECUTED` actions,
    which every model predicts and executes; both with the mean-action baseline of the same
    steps. A Stage-2 model counts its backbone's steps too, so every model shares one step axis.
    """
    import torch
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_decowam.evaluation.protocol import split_episodes
    from lerobot_decowam.evaluation.replay import (
        DEFAULT_SEED,
        factor_channels,
        load_policy,
        load_replay_dataset,
        predict_samples,
        replay_samples,
        score,
    )

    saved = sorted(p for p in (work / trained(name) / "checkpoints").glob("[0-9]*") if p.is_dir())
    config = PreTrainedConfig.from_pretrained(saved[-1] / "pretrained_model")
    dataset = load_replay_dataset(data, REPO_ID, config)
    episodes, _ = split_episodes(data, "val")
    # The same samples for every model: those whose 48-action chunk is mostly recorded.
    indices = replay_samples(dataset, episodes, REPLAY_SAMPLES, horizon=48)
    offset = start_step(work, name) if "backbone" in MODELS[trained(name)] else 0
    curve: dict[str, list] = {key: [] for key in ("steps", "a_mse", "a_mse_mean_action", "a_mse_executed",
                                                  "a_mse_executed_mean_action")}  # fmt: skip
    for folder in saved:
        policy, preprocessor, postprocessor = load_policy(folder / "pretrained_model", device="cpu")
        for key, value in MODELS[name].get("policy", {}).items():
            setattr(policy.config, key, value)
        torch.manual_seed(DEFAULT_SEED)
        replayed = predict_samples(policy, preprocessor, dataset, indices, 4, False, postprocessor, dataset.meta.stats)
        whole, _ = score(replayed, factor_channels(policy.config))
        executed, _ = score(replayed, {}, horizon=EXECUTED)
        curve["steps"].append(offset + int(folder.name))
        curve["a_mse"].append(whole.a_mse)
        curve["a_mse_mean_action"].append(whole.a_mse_mean_action)
        curve["a_mse_executed"].append(executed.a_mse)
        curve["a_mse_executed_mean_action"].append(executed.a_mse_mean_action)
    return curve


def start_gains(work: Path, data: Path, name: str) -> dict[str, float]:
    """Per base channel, how far the final checkpoint's first commands follow the recorded ones.

    `decowam-start-commands` over the training demonstrations' first frames, where only the cameras
    tell the episodes apart (gain 1: it follows them in full, 0: the same command everywhere), over
    the first `EXECUTED` actions, which every model predicts.
    """
    steps = json.loads((checkpoint(work, name) / "train_config.json").read_text())["steps"]
    out = work / f"{name}_start" / str(steps)
    record = out / "start_commands.json"
    if not record.is_file():
        command = [sys.executable, "-m", "lerobot_decowam.cli.start_commands", "--dataset-root", str(data),
                   "--repo-id", REPO_ID, "--split", "train", "--checkpoint", f"{name}={checkpoint(work, name)}",
                   "--steps", str(EXECUTED), "--output", str(out), "--device", "cpu"]  # fmt: skip
        run(command, work / f"{name}_start.log")
    return {fit["channel"]: fit["gain"] for fit in json.loads(record.read_text())["fits"][name]}


def learning_curves(work: Path, data: Path, name: str, curves: dict) -> dict:
    """`name`'s replay curve and logged losses, continuing the run it starts from (`curves`)."""
    curve = replay_curve(work, data, name)
    spec = MODELS[trained(name)]
    losses = {} if "averages" in spec else logged_losses(work, name)
    start = spec.get("backbone") or spec.get("resume_from") or spec.get("averages")
    if start is not None:
        # Its first points are where it starts: the backbone (Stage 2's paths start as the identity)
        # or the resumed run, whose folder holds its checkpoints and whose log holds only its own
        # steps; a weight average's one point follows the whole curve of the run it averages.
        if start not in curves:  # a checkpoint copied into this folder and not evaluated here
            curves[start] = learning_curves(work, data, start, curves)
        before = curves[start]
        if "backbone" in spec:
            cut = sum(1 for step in before["steps"] if step <= start_step(work, name))
        else:
            cut = len(before["steps"]) if "averages" in spec else 0
        curve = {key: before[key][:cut] + values for key, values in curve.items()}
        if "resume_from" in spec:
            losses = {key: before["losses"].get(key, []) + pairs for key, pairs in losses.items()}
        elif "averages" in spec:
            losses = before["losses"]
    return {**curve, "losses": losses}


def plot_curves(work: Path, name: str, curve: dict) -> None:
    """`<name>_curves.png`: held-out replay against steps above, each logged loss term below."""
    from lerobot_decowam.evaluation.plots import plot_learning_curves

    losses = curve["losses"]
    plot_learning_curves(
        curve["steps"],
        {
            "held-out A-MSE, whole chunk": curve["a_mse"],
            "mean action, whole chunk": curve["a_mse_mean_action"],
            f"held-out A-MSE, first {EXECUTED} actions": curve["a_mse_executed"],
            f"mean action, first {EXECUTED} actions": curve["a_mse_executed_mean_action"],
        },
        {key: [value for _, value in pairs] for key, pairs in losses.items()},
        work / f"{name}_curves.png",
        smooth=1,
        loss_steps={key: [step for step, _ in pairs] for key, pairs in losses.items()},
    )


def run_label(task: str, demonstrations: str) -> tuple[str, str]:
    """(BENCHMARKS.md section, figure prefix) of a run; a clean run's are the task's and its variant's."""
    from lerobot_decowam.sim.legged.env_config import TASKS

    if demonstrations == "clean":
        return task, TASKS[task]
    return f"{task}:{demonstrations}", f"{TASKS[task]}_{demonstrations}"


def markers(section: str) -> tuple[str, str]:
    """The comments around `section`'s part of BENCHMARKS.md: a task, or a task and its demonstrations."""
    return f"<!-- closed-loop:{section}:begin -->", f"<!-- closed-loop:{section}:end -->"


def results_table(work: Path, names: list[str], curves: dict, prefix: str) -> list[str]:
    """One markdown table: every model's budget, held-out replay and closed-loop stages, and its videos."""
    from lerobot_decowam.sim.legged.progress import STAGES

    rates = json.loads((work / "stage_progress.json").read_text())
    measures = work / "measures.json"  # from the env's episode records, where the evaluations wrote them
    completion = json.loads(measures.read_text())["table_vii_a"] if measures.is_file() else {}
    first = curves[names[0]]
    lines = [
        f"| model | steps | training time (min) | held-out A-MSE | A-MSE, first {EXECUTED} actions | "
        + " | ".join(f"{stage} (%)" for stage in STAGES) + " | mean completion time (s) | "
        + f"start gain, first {EXECUTED} actions ({', '.join(START_CHANNELS)}) | videos |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(STAGES) + "---:|---:|---|",
        f"| always the mean action | | | {first['a_mse_mean_action'][-1]:.3f} | "
        f"{first['a_mse_executed_mean_action'][-1]:.3f} |" + " |" * len(STAGES) + " | 0 | |",
    ]  # fmt: skip
    if EXPERT in rates["rates"]:  # the ceiling: it reads the true state
        seconds = completion.get(EXPERT, {}).get("completion_time_s")
        lines.append(f"| {EXPERT} | | | | | " + " | ".join(f"{rates['rates'][EXPERT][s]:.0f}" for s in STAGES)
                     + f" | {'' if seconds is None else f'{seconds:.1f}'} | 1 | |")  # fmt: skip
    for name in names:
        curve, row = curves[name], rates["rates"][name]
        videos = example_videos(work, name, prefix)
        links = ", ".join(f"[{kind}]({FIGURES_LINK}/{path.name})" for kind, path in sorted(videos.items()))
        whole = f"{curve['a_mse'][-1]:.3f}" + ("" if curve["a_mse_mean_action"][-1] == first["a_mse_mean_action"][-1]
                                               else f" ({curve['a_mse_mean_action'][-1]:.3f})")  # fmt: skip
        seconds = completion.get(name, {}).get("completion_time_s")
        start = curve.get("start_gains", {})
        gains = ", ".join(f"{start[c]:.2f}" if c in start else "-" for c in START_CHANNELS) if start else ""
        lines.append(
            f"| {name} | {curve['steps'][-1]} | {step_seconds(work, name) / 60:.0f} | {whole} | "
            f"{curve['a_mse_executed'][-1]:.3f} | "
            + " | ".join(f"{row[s]:.0f}" for s in STAGES)
            + f" | {'' if seconds is None else f'{seconds:.1f}'} | {gains} | {links} |"
        )
    return lines


def update_benchmarks_md(work: Path, names: list[str], curves: dict, task: str, demonstrations: str) -> list[str]:
    """Replace the closed-loop section of `task` and `demonstrations` in BENCHMARKS.md with the tables,
    plots and videos of `names`.

    Figures are named after the task's variant and the demonstrations (`short_act_failure.mp4`,
    `near_recovery_decowam_stage1_success.mp4`), so runs never overwrite each other's. Returns the table.
    """
    section, prefix = run_label(task, demonstrations)
    FIGURES.mkdir(exist_ok=True)
    table = results_table(work, names, curves, prefix)
    lines = ["", *table, ""]
    measures = work / "measures.json"
    if measures.is_file():  # Table VII(b) from the env's episode records, with the perturbed evaluations
        from lerobot_decowam.sim.legged.robustness import closure_lines, table_b_lines

        tables = json.loads(measures.read_text())
        lines += [*table_b_lines(tables["table_vii_b"], tables["episodes"]), ""]
        closed = closure_lines(tables.get("first_closure", {}))
        if closed:
            lines += ["First closure of the gripper (its centre seen from the cube; medians):", "", *closed, ""]
    progress = publish(work / "stage_progress.png", f"{prefix}_stage_progress.png")
    lines += [f"![stage progress]({FIGURES_LINK}/{progress.name})", ""]
    shown: set[str] = set()  # a sampling variant replays its model's checkpoint: the same curves, shown once
    for name in names:
        curve = work / f"{name}_curves.png"
        if curve.is_file() and (published := publish(curve, f"{prefix}_{curve.name}")).name not in shown:
            shown.add(published.name)
            lines.append(f"![{name} learning curves]({FIGURES_LINK}/{published.name})")
    lines.append("")
    replace_section(REPO / "BENCHMARKS.md", *markers(section), lines)
    return table


def recipe_field(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"--set {text!r} must be FIELD=VALUE, e.g. 'image_size=[96,256]'")
    return name, value


def recipe_label(
    demonstrations: str,
    schedule: str,
    fields: dict[str, str],
    stage1: int,
    stage2: int,
    fit_vae: int = 0,
    demos: int = DEMOS,
) -> str:
    """The name of a run's work folder and section: its demonstrations, then what it changes of the
    recipe (`pushed_cosine`, `pushed_demos-240`, `pushed_s1-15000`, `pushed_image_size-96x256`,
    `pushed_fitvae-500`)."""
    parts = [demonstrations] + ([schedule] if schedule != "constant" else [])
    parts += [f"demos-{demos}"] if demos != DEMOS else []
    parts += [f"s1-{stage1}"] if stage1 != STAGE1_STEPS else []
    parts += [f"s2-{stage2}"] if stage2 != STAGE2_STEPS else []
    parts += [f"fitvae-{fit_vae}"] if fit_vae else []
    # `[96,256]` -> 96x256, `[]` -> none
    parts += [f"{key}-{re.sub(r'[^0-9A-Za-z.]+', 'x', value).strip('x') or 'none'}" for key, value in fields.items()]
    return "_".join(parts)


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
        "--set", dest="fields", action="append", default=[], type=recipe_field, metavar="FIELD=VALUE",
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
        "--peer-steps", action="append", default=[], type=recipe_field, metavar="MODEL=STEPS",
        help="ACT's or Diffusion Policy's training steps instead of its default (act=1000: a DECOWAM run's budget)",
    )  # fmt: skip
    args = parser.parse_args()
    for peer, steps in args.peer_steps:
        if peer not in ("act", "diffusion") or not steps.isdigit():
            parser.error(f"--peer-steps takes act=STEPS or diffusion=STEPS, got {peer}={steps}.")
        spec = MODELS[peer]
        spec["args"] = [*(arg for arg in spec["args"] if not arg.startswith("--steps=")), f"--steps={steps}"]
    label = recipe_label(
        args.demonstrations, args.schedule, dict(args.fields), args.stage1_steps, args.stage2_steps, args.fit_vae,
        args.demos,
    )  # fmt: skip
    section, _ = run_label(args.task, label)
    # Every command runs from the repository root, so paths given relative to the caller's folder are resolved here.
    args.work = args.work.resolve() if args.work else REPO / "outputs" / "bench" / section.replace(":", "_")
    args.data = args.data.resolve() if args.data else None
    wanted = set(args.models.split(","))
    # The DECOWAM models of these steps (which runs save enough checkpoints to average), in MODELS' order.
    peers = {name: spec for name, spec in MODELS.items() if spec["family"] not in DECOWAM_MODEL_FAMILIES}
    MODELS.clear()
    MODELS.update({**decowam_models(args.schedule, RECIPE, args.stage1_steps, args.stage2_steps), **peers})
    names = [name for name, spec in MODELS.items() if spec["family"] in wanted or name in wanted]
    if not names:
        parser.error(f"--models must name some of {sorted({s['family'] for s in MODELS.values()} | set(MODELS))}")
    args.work.mkdir(parents=True, exist_ok=True)
    data = record(args.work, TASKS[args.task], args.demos, DEMONSTRATIONS[args.demonstrations], args.data)
    fields = {**RECIPE, **dict(args.fields)}
    if args.fit_vae:
        vae = fitted_vae(args.work, data, args.fit_vae, fields["image_size"])
        fields.update(vae_kind="pretrained", vae_model_id=str(vae))
    MODELS.update(decowam_models(args.schedule, fields, args.stage1_steps, args.stage2_steps))
    untrained = [run_of(name) for name in names if not is_trained(args.work, name)]
    decowam = any(MODELS[name]["family"] in DECOWAM_FAMILIES for name in untrained)
    cache = latent_cache(args.work, data, fields) if args.latent_cache and decowam else None
    seconds = {name: train(args.work, data, name, cache) for name in names}
    kinds = ["none", *args.perturbations]
    for kind in kinds:
        for name in names:
            evaluate(args.work, name, args.episodes, args.task, kind)
        evaluate_expert(args.work, args.episodes, args.task, kind)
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
