"""The replay protocol: several checkpoints on one fixed split, same samples, same noise, one table.

`compare` is what `decowam-replay` and the demo run. It writes, into its output folder:
- `replay.json`: every metric per checkpoint, the dataset indices and the split's manifest hash;
- `replay.md`: the table, with each metric's change relative to the first (reference) checkpoint;
- `action_chunk.png` and `predicted_frames.png`: the first sample's predictions.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from draccus.utils import ParsingError
from lerobot.configs.policies import PreTrainedConfig
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.utils.import_utils import register_third_party_plugins

from ..backbone.normalization import normalizer_statistics, statistics_differ, statistics_gap
from ..configuration_decowam import DecowamConfigError
from .plots import plot_action_chunks, plot_frames
from .replay import (
    DEFAULT_SEED,
    ReplayResult,
    chunk_start,
    factor_channels,
    load_policy,
    load_replay_dataset,
    predict_samples,
    replay_samples,
    score,
)

SPLITS_FILE = Path("meta") / "armdog" / "splits.json"
# (field, column title, lower is better); rows missing a field (no video) show a dash.
COLUMNS = (
    ("f_mse", "F-MSE", True),
    ("psnr", "PSNR", False),
    ("ssim", "SSIM", False),
    ("lpips", "LPIPS", True),
    ("a_mse", "A-MSE", True),
    ("a_mae", "A-MAE", True),
    ("a_l2", "A-L2", True),
    ("a_mse_arm", "A-MSE arm", True),
    ("a_mse_base", "A-MSE base", True),
    ("a_roughness", "roughness", True),
)
# PSNR is already logarithmic, so its change is given in dB as in the paper, not in percent.
ABSOLUTE_CHANGE = {"psnr": "dB"}
# The action channels drawn in `action_chunk.png`: arm joint 0, gripper, base vx and yaw rate.
PLOTTED_CHANNELS = (0, 6, 7, 9)


def split_episodes(dataset_root: str | Path, split: str) -> tuple[list[int], str]:
    """The episode indices and manifest hash of `split` in the converter's `meta/armdog/splits.json`."""
    path = Path(dataset_root) / SPLITS_FILE
    if not path.is_file():
        raise ValueError(
            f"{path} does not exist: --split needs a dataset written by the ARMDOG converter with --splits; "
            "pass --episodes instead."
        )
    splits = json.loads(path.read_text())["splits"]
    if split not in splits:
        raise ValueError(f"Split {split!r} is not in {path}; it holds {sorted(splits)}.")
    if not splits[split]["episode_indices"]:
        raise ValueError(f"Split {split!r} in {path} holds no episodes.")
    return list(splits[split]["episode_indices"]), splits[split]["hash"]


def checkpoint_config(name: str, checkpoint: str | Path) -> PreTrainedConfig:
    """The policy config of a local `pretrained_model` folder or a Hub id, or one sentence saying why not."""
    local = Path(checkpoint)
    if local.exists() and not (local / "config.json").is_file():
        raise ValueError(f"Checkpoint {name!r} ({checkpoint}) has no config.json; expected a pretrained_model folder.")
    register_third_party_plugins()  # policy types of other installed plugins, as lerobot-eval does
    try:
        return PreTrainedConfig.from_pretrained(checkpoint)
    # Hub errors (offline, not found, bad id) are OSError or ValueError; a bad DECOWAM field DecowamConfigError.
    except (OSError, ValueError, ParsingError, DecowamConfigError) as exc:
        where = "a local folder or a Hub id" if not local.exists() else "a valid config.json"
        # draccus wraps the config's own one-sentence error; that sentence is the one worth showing.
        cause = exc.__cause__ if isinstance(exc, ParsingError) and exc.__cause__ is not None else exc
        raise ValueError(f"Checkpoint {name!r} ({checkpoint}) cannot be loaded as {where}: {cause}") from exc


def check_same_interface(checkpoints: dict[str, str | Path]) -> dict[str, PreTrainedConfig]:
    """Every checkpoint's config, after checking they all predict the same action vector.

    Policies may read the dataset differently (frames, history, chunk length): each loads it
    through its own delta timestamps, and replay scores the action steps all of them predict.
    """
    configs, reference_name, reference = {}, None, None
    for name, checkpoint in checkpoints.items():
        config = checkpoint_config(name, checkpoint)
        outputs = {k: list(f.shape) for k, f in config.output_features.items()}
        if reference is None:
            reference_name, reference = name, outputs
        elif outputs != reference:
            raise ValueError(
                f"Checkpoints {reference_name!r} and {name!r} differ in their output features "
                f"({reference} against {outputs}); replay compares models on the same action targets."
            )
        configs[name] = config
    return configs


def statistics_note(name: str, checkpoint: str | Path, preprocessor, dataset_stats: dict) -> str | None:
    """One sentence when `checkpoint` normalizes with other statistics than the dataset's, else None."""
    gap = statistics_gap(dataset_stats, normalizer_statistics(preprocessor))
    if not statistics_differ(gap):
        return None
    described = ", ".join(
        f"{key} mean shift up to {g['mean_shift_std']:.2f} std and std ratio up to {g['std_ratio']:.2f}"
        for key, g in gap.items()
    )
    return (
        f"{name!r} was trained with other statistics than this dataset's ({described}); its chunks are "
        "unnormalized with its own and scored in the dataset's."
    )


def compare(
    checkpoints: dict[str, str | Path],
    dataset_root: str | Path,
    repo_id: str,
    output: str | Path,
    episodes: list[int] | None = None,
    split: str | None = None,
    samples: int = 16,
    batch_size: int = 4,
    seed: int = DEFAULT_SEED,
    with_video: bool = True,
    device: str | None = None,
) -> dict[str, ReplayResult]:
    """Replay every checkpoint on the same `samples` indices of `split` (or `episodes`); write the results."""
    if not checkpoints:
        raise ValueError("Give at least one checkpoint to replay.")
    if (episodes is None) == (split is None):
        raise ValueError("Give exactly one of a split name and a list of episodes.")
    if not (Path(dataset_root) / "meta" / "info.json").is_file():
        raise ValueError(f"{dataset_root} is not a LeRobotDataset: it has no meta/info.json.")
    split_hash = None
    if split is not None:
        episodes, split_hash = split_episodes(dataset_root, split)
    meta = LeRobotDatasetMetadata(repo_id, root=dataset_root)
    missing = sorted(set(episodes) - set(range(meta.total_episodes)))
    if missing:
        raise ValueError(
            f"Episodes {missing} are not in the dataset at {dataset_root}, which holds {meta.total_episodes}."
        )
    configs = check_same_interface(checkpoints)
    # The channel roles of the first checkpoint that names them (DECOWAM's) score every policy's factors.
    factors = next((f for f in map(factor_channels, configs.values()) if f), {})
    views: dict[str, object] = {}

    def view(config):
        key = json.dumps(resolve_delta_timestamps(config, meta), sort_keys=True)
        if key not in views:
            views[key] = load_replay_dataset(dataset_root, repo_id, config)
        return views[key]

    horizon = min(len(c.action_delta_indices or [0]) - chunk_start(c) for c in configs.values())
    indices = replay_samples(view(next(iter(configs.values()))), episodes, samples, horizon=horizon)
    replayed, notes = {}, []
    for name, checkpoint in checkpoints.items():
        policy, preprocessor, postprocessor = load_policy(checkpoint, seed, device)
        torch.manual_seed(seed)
        replayed[name] = predict_samples(
            policy, preprocessor, view(configs[name]), indices, batch_size, with_video, postprocessor, meta.stats
        )
        note = statistics_note(name, checkpoint, preprocessor, meta.stats)
        if note:
            print(note)
            notes.append(note)
    steps = min(r.predicted.shape[1] for r in replayed.values())
    results, examples = {}, {}
    for name, r in replayed.items():
        results[name], examples[name] = score(r, factors, steps)

    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    record = {
        "dataset": repo_id,
        "split": split,
        "split_hash": split_hash,
        "episodes": episodes,
        "indices": indices,
        "seed": seed,
        "scored_steps": steps,
        "statistics_notes": notes,
        "checkpoints": {name: str(path) for name, path in checkpoints.items()},
        "results": {name: r.as_dict() for name, r in results.items()},
    }
    (out / "replay.json").write_text(json.dumps(record, indent=2))
    (out / "replay.md").write_text(markdown_table(results, len(indices), steps, notes))
    names = meta.features["action"]["names"] or []
    channels = [c for c in PLOTTED_CHANNELS if c < meta.features["action"]["shape"][0]]
    plot_action_chunks(examples, names, channels, out / "action_chunk.png")
    if any(e.predicted_frames is not None for e in examples.values()):
        plot_frames({k: e for k, e in examples.items() if e.predicted_frames is not None}, out / "predicted_frames.png")
    return results


def markdown_table(
    results: dict[str, ReplayResult], samples: int, steps: int | None = None, notes: list[str] | None = None
) -> str:
    """The replay table; each later row also shows its change against the first row, in percent."""
    with_video = any(r.f_mse is not None for r in results.values())
    # LPIPS stays in the table as "n/a" when it could not be computed, so its absence is visible.
    columns = [
        c
        for c in COLUMNS
        if any(getattr(r, c[0]) is not None for r in results.values()) or (c[0] == "lpips" and with_video)
    ]
    reference = next(iter(results.values()))
    lines = [
        "| model | " + " | ".join(title + ("↓" if lower else "↑") for _, title, lower in columns) + " |",
        "|---|" + "---:|" * len(columns),
    ]
    for row, (name, result) in enumerate(results.items()):
        cells = []
        for field, _, _ in columns:
            value, base = getattr(result, field), getattr(reference, field)
            cell = ("n/a" if field == "lpips" else "-") if value is None else f"{value:#.4g}"
            if row > 0 and value is not None and field in ABSOLUTE_CHANGE:
                cell += f" ({value - base:+.2f} {ABSOLUTE_CHANGE[field]})"
            elif row > 0 and value is not None and base:
                cell += f" ({100.0 * (value - base) / abs(base):+.1f}%)"
            cells.append(cell)
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append(
        f"\n{samples} samples{f', the first {steps} actions of each chunk' if steps else ''}. "
        "A-* in the dataset's normalized action units over the full action vector, A-MSE arm and "
        "base over the arm (joints and gripper) and base-velocity channels; roughness is the mean squared "
        "change between consecutive predicted actions over the recorded one's (1: as smooth as the recording); "
        f"always predicting the mean action gives A-MSE {reference.a_mse_mean_action:#.4g}. "
        "F-MSE, PSNR (dB), global SSIM and LPIPS (AlexNet) on [0, 1] pixels, over recorded future frames.\n"
    )
    lines.extend(f"{note}\n" for note in notes or [])
    missing = {r.lpips_unavailable for r in results.values() if r.lpips_unavailable}
    if missing:
        lines.append(f"LPIPS is unavailable: {'; '.join(sorted(missing))}.\n")
    return "\n".join(lines)
