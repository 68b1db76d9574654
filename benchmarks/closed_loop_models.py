"""What the closed-loop benchmark trains: the recipe, the demonstrations, the models, and a run's name.

`MODELS` is the registry every step of `closed_loop.py` reads; its `main` rebuilds the DECOWAM
entries for the steps and fields it is given (`decowam_models`), in place, so every module that
imported the dict sees them.
"""

from __future__ import annotations

import itertools
import json
import re
from pathlib import Path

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
# The same at the size of BDP-SR's push (`perturbation.PerturbationOptions`' defaults: 10 cm and 0.15
# rad, twice and nearly four times PUSH, at the same time after the approach), so that the models
# have seen the expert come back from the push they are measured under.
PUSH_PROTOCOL = "kind=base,stage=approach,delay_s=0.5,distance=0.1,yaw=0.15,duration_s=0.4"
PUSHED_PROTOCOL_NO_PAUSES = ["--perturbation", PUSH_PROTOCOL, "--perturbed-fraction", "0.5", "--no-pauses"]
# The same with the arm descending while the base docks (`record --reach-within 0.03`). Without it the
# expert hovers over the cube while its base creeps the last 3 cm (about 0.7 s), and the no-pause
# models docked and then hovered: one frame does not show whether the base has docked.
PUSHED_COORDINATED = [*PUSHED_NO_PAUSES, "--reach-within", "0.03"]
# The no-pause pushed demonstrations with the imperfect docks of DOCK_ERROR as well. Trained on the
# pushed ones alone, the models' grasps land where their base docked: the gripper closes as far
# past the cube as the base stopped short of the expert's docking pose, because no demonstration
# shows the arm reaching from elsewhere.
PUSHED_DOCK_ERROR_NO_PAUSES = [*PUSHED_NO_PAUSES, *DOCK_ERROR]
DEMONSTRATIONS = {
    "clean": [],
    "recovery": RECOVERY,
    "pushed": PUSHED,
    "dock_error": DOCK_ERROR,
    "pushed_dock_error": [*PUSHED, *DOCK_ERROR],
    "pushed_docked": PUSHED_TWICE,
    "pushed_no_pauses": PUSHED_NO_PAUSES,
    "pushed_protocol_no_pauses": PUSHED_PROTOCOL_NO_PAUSES,
    "pushed_coordinated": PUSHED_COORDINATED,
    "pushed_dock_error_no_pauses": PUSHED_DOCK_ERROR_NO_PAUSES,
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
LOG_FREQ = 100  # steps between the intervals `lerobot-train` logs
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
    models = {
        "decowam_stage1": {"family": "decowam", "args": stage1},
        "decowam_stage1_control": control,
        "decowam_stage2": {"family": "decowam", "args": stage2, "backbone": "decowam_stage1"},
        **averaged,
    }
    # Sampling variants: every trained model's checkpoint (an average's too) evaluated and replayed with
    # other inference settings, no training of their own (`evaluates`); not in any family `make bench` runs.
    variants = {
        f"{base}_{variant}": {"family": "decowam_sampling", "evaluates": base, "policy": policy}
        for base in models
        for variant, policy in SAMPLING_VARIANTS.items()
    }
    return {**models, **variants}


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


def recording_shares(demos: int, workers: int) -> list[list[tuple[int, int]]]:
    """The training seeds of `train_seed_ranges(demos)` in at most `workers` shares of equal size (within
    one episode), each as the (first seed, count) runs it records one after the other."""
    seeds = [seed for start, count in train_seed_ranges(demos) for seed in range(start, start + count)]
    size, extra = divmod(len(seeds), max(1, workers))
    bounds = [i * size + min(i, extra) for i in range(min(workers, len(seeds)) + 1)]
    shares = []
    for share in (seeds[first:end] for first, end in zip(bounds, bounds[1:], strict=False)):
        # Consecutive seeds keep the same difference to their position in the share: one run each.
        runs = [[seed for _, seed in run] for _, run in itertools.groupby(enumerate(share), lambda p: p[1] - p[0])]
        shares.append([(run[0], len(run)) for run in runs])
    return shares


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


def continued_run(source: Path, steps: int) -> dict:
    """The spec of a Stage 1 that continues `source`, another work folder's finished DECOWAM run (a
    `decowam_stage1` or `decowam_stage1_control`), to `steps`, or takes it as it is when it trained
    those steps already; one sentence where it cannot."""
    config = source / "checkpoints" / "last" / "pretrained_model" / "train_config.json"
    timing = source.parent / f"{source.name}.train_seconds"
    if not config.is_file() or not timing.is_file():
        raise SystemExit(
            f"--stage1-from {source} is not a finished run of a work folder: expected "
            f"{config.relative_to(source)} in it and {timing.name} beside it."
        )
    done = reached_step(source)
    if done > steps:
        raise SystemExit(
            f"--stage1-from {source} has trained {done} steps, so --stage1-steps must be at least that; got {steps}."
        )
    return {"family": "decowam", "continues": source, "steps": steps}


def work_demonstrations(work: Path, task: str) -> str | None:
    """The demonstrations a work folder of `task` was recorded with, read from its name
    (`{task}_{recipe_label}`, `{task}` alone for clean ones); None for a folder named otherwise."""
    if work.name == task:
        return "clean"
    label = work.name.removeprefix(f"{task}_")
    named = [kind for kind in DEMONSTRATIONS if label == kind or label.startswith(f"{kind}_")]
    return max(named, key=len) if label != work.name and named else None


def reached_step(run: Path) -> int:
    """The step of `run`'s last saved checkpoint: where an interrupted run stopped, unlike the
    `steps` of its `train_config.json`, which are those it was started for."""
    return int((run / "checkpoints" / "last").resolve().name)


LOGGED_LOSS, LOGGED_UPDATE = re.compile(r"\bloss:-?[\d.]"), re.compile(r"\bupdt_s:[\d.]")
PROGRESS = re.compile(r"\| *\d+/\d+ \[(?:(\d+):)?(\d+):(\d+)<")  # tqdm's `| 1044/90000 [02:14<`


def logs_an_interval(line: str) -> bool:
    """Whether a `lerobot-train` log line is one of its logged intervals (its losses and step timers)."""
    return bool(LOGGED_LOSS.search(line) and LOGGED_UPDATE.search(line))


def log_until_checkpoint(log: str, step: int) -> tuple[str, float]:
    """An interrupted run's `lerobot-train` log cut after the interval it logged at `step`, its last
    checkpoint's, and the training seconds its progress bars had counted there: what a resumed run keeps,
    since it trains the steps after that checkpoint again (LeRobot logs a step before saving it). A log
    resumed before holds one bar per `lerobot-train` run, each counting from 0: their times add."""
    wanted, seen, end = step // LOG_FREQ, 0, 0
    for line in re.finditer(r"[^\r\n]*[\r\n]?", log):
        if seen == wanted:
            break
        seen += logs_an_interval(line.group())
        end = line.end()
    if seen < wanted:
        raise SystemExit(f"The log of the run to resume holds {seen} logged intervals, not the {wanted} up to its "
                         f"last checkpoint at step {step}; remove the run to train it again.")  # fmt: skip
    finished, last = 0, 0
    for hours, minutes, seconds in PROGRESS.findall(log[:end]):
        elapsed = 3600 * int(hours or 0) + 60 * int(minutes) + int(seconds)
        if elapsed < last:  # the bar of the next run, resumed
            finished += last
        last = elapsed
    return log[:end], finished + last


def run_logs(run: Path) -> list[Path]:
    """The `lerobot-train` logs of `run` and of the runs it resumed, oldest first: a control's log
    holds only its own steps, after those of the Stage 1 it resumed (`MODELS`' naming)."""
    before = MODELS.get(run.name, {}).get("resume_from")
    return [*(run_logs(run.parent / before) if before else []), run.parent / f"{run.name}.log"]


def is_trained(work: Path, name: str) -> bool:
    """Whether the training run of `name` finished: its checkpoint and its wall time are saved."""
    return checkpoint(work, name).is_dir() and (work / f"{trained(name)}.train_seconds").is_file()


def label_value(value: str) -> str:
    """A `--set` value in a run's name: `[96,256]` -> 96x256, `[]` -> none, and an object by its
    keys, `{"patch_size":[1,1,1]}` -> patch_size-1x1x1."""
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = None
    if isinstance(parsed, dict) and parsed:
        return "_".join(f"{key}-{label_value(json.dumps(item))}" for key, item in parsed.items())
    return re.sub(r"[^0-9A-Za-z.]+", "x", value).strip("x") or "none"


def recipe_label(
    demonstrations: str,
    schedule: str,
    fields: dict[str, str],
    stage1: int,
    stage2: int,
    fit_vae: int = 0,
    demos: int = DEMOS,
    object_in_state: bool = False,
    stage1_demonstrations: str | None = None,
) -> str:
    """The name of a run's work folder and section: its demonstrations, then what it changes of the
    recipe (`pushed_cosine`, `pushed_demos-240`, `pushed_s1-15000`, `pushed_image_size-96x256`,
    `pushed_fitvae-500`, `pushed_object_in_state`); a Stage 1 continued from a run on other
    demonstrations names those (`pushed_s1on-clean`), so it is not taken for one trained on these."""
    parts = [demonstrations] + ([schedule] if schedule != "constant" else [])
    parts += [f"s1on-{stage1_demonstrations}"] if stage1_demonstrations not in (None, demonstrations) else []
    parts += [f"demos-{demos}"] if demos != DEMOS else []
    parts += [f"s1-{stage1}"] if stage1 != STAGE1_STEPS else []
    parts += [f"s2-{stage2}"] if stage2 != STAGE2_STEPS else []
    parts += [f"fitvae-{fit_vae}"] if fit_vae else []
    parts += [f"{key}-{label_value(value)}" for key, value in fields.items()]
    parts += ["object_in_state"] if object_in_state else []
    return "_".join(parts)
