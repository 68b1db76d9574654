"""Which state/action statistics Stage 2 normalizes with: by default its frozen backbone's.

A frozen backbone only computes what it was trained to compute on inputs normalized as in
its training. Stage 2 on a new dataset would otherwise re-normalize with that dataset's
statistics, silently shifting every input and target the backbone sees. So Stage 2 takes the
state and action statistics from the backbone checkpoint's saved preprocessor;
`stage2_normalization="dataset"` keeps the new dataset's (a backbone trained on another
embodiment, whose statistics mean nothing here). Either way the log says once which were used
and how far the two sets differ.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np
from lerobot.processor import NormalizerProcessorStep, PolicyProcessorPipeline
from lerobot.utils.constants import ACTION, OBS_STATE

from .reference import resolve_backbone_dir

logger = logging.getLogger(__name__)

PREPROCESSOR_FILE = "policy_preprocessor.json"
NORMALIZED_KEYS = (OBS_STATE, ACTION)
CHOICES = ("backbone", "dataset")


def backbone_statistics(backbone_dir: Path) -> dict[str, dict[str, np.ndarray]]:
    """The state/action statistics of the normalizer saved beside the backbone's weights.

    Raises one sentence when the backbone has no saved preprocessor or it normalizes neither.
    """
    if not (backbone_dir / PREPROCESSOR_FILE).is_file():
        raise FileNotFoundError(
            f"Backbone {backbone_dir} has no {PREPROCESSOR_FILE}, so the statistics it was trained with are unknown; "
            "pass --policy.stage2_normalization=dataset to normalize with this dataset's."
        )
    pipeline = PolicyProcessorPipeline.from_pretrained(backbone_dir, config_filename=PREPROCESSOR_FILE)
    stats = normalizer_statistics(pipeline)
    if stats:
        return stats
    raise ValueError(
        f"Backbone {backbone_dir}'s preprocessor holds no statistics for {list(NORMALIZED_KEYS)}; "
        "pass --policy.stage2_normalization=dataset to normalize with this dataset's."
    )


def normalizer_statistics(pipeline: PolicyProcessorPipeline) -> dict[str, dict[str, np.ndarray]]:
    """The state/action statistics a preprocessor's normalizer step holds (empty if it has none)."""
    for step in pipeline.steps:
        if isinstance(step, NormalizerProcessorStep):
            stats = {key: step.stats[key] for key in NORMALIZED_KEYS if key in (step.stats or {})}
            return {key: {k: np.asarray(v) for k, v in value.items()} for key, value in stats.items()}
    return {}


def statistics_differ(gap: dict[str, dict[str, float]], tolerance: float = 1e-3) -> bool:
    """Whether a `statistics_gap` is more than float round-off."""
    return any(g["mean_shift_std"] > tolerance or g["std_ratio"] > 1 + tolerance for g in gap.values())


def statistics_gap(ours: dict[str, dict[str, Any]], theirs: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """Per key: the largest mean shift in units of `theirs`' std, and the largest std ratio (>= 1)."""
    gap = {}
    for key in NORMALIZED_KEYS:
        if key not in ours or key not in theirs:
            continue
        mean_a, std_a = (np.asarray(ours[key][s], dtype=np.float64) for s in ("mean", "std"))
        mean_b, std_b = (np.asarray(theirs[key][s], dtype=np.float64) for s in ("mean", "std"))
        if mean_a.shape != mean_b.shape:
            raise ValueError(
                f"`{key}` statistics of shapes {mean_a.shape} and {mean_b.shape} cannot be compared: "
                "the two were computed for different feature sizes."
            )
        # Constant channels (padding) have std 0 in both; they count as unshifted and unscaled.
        scale = np.where(std_b > 1e-8, std_b, 1.0)
        ratio = np.maximum(std_a, 1e-8) / np.maximum(std_b, 1e-8)
        ratio = np.where((std_a < 1e-8) & (std_b < 1e-8), 1.0, np.maximum(ratio, 1.0 / ratio))
        gap[key] = {"mean_shift_std": float((np.abs(mean_a - mean_b) / scale).max()), "std_ratio": float(ratio.max())}
    return gap


def stage2_statistics(config, dataset_stats: dict[str, dict[str, Any]] | None) -> dict[str, dict[str, Any]] | None:
    """The statistics the preprocessor of `config` normalizes with (see the module docstring)."""
    if config.stage != 2 or config.backbone_path is None or config.backbone_embedded:
        return dataset_stats
    if config.stage2_normalization not in CHOICES:
        raise ValueError(f"`stage2_normalization` must be one of {CHOICES}, got {config.stage2_normalization!r}.")
    backbone_dir, _ = resolve_backbone_dir(config.backbone_path, config.backbone_revision)
    theirs = backbone_statistics(backbone_dir)
    gap = statistics_gap(dataset_stats or {}, theirs) if dataset_stats else {}
    described = "; ".join(
        f"{key}: mean shift up to {g['mean_shift_std']:.2f} backbone std, std ratio up to {g['std_ratio']:.2f}"
        for key, g in gap.items()
    )
    if config.stage2_normalization == "dataset":
        logger.info(
            "DECOWAM Stage 2 normalizes state and action with this dataset's statistics, not the backbone's (%s).",
            described or "no dataset statistics to compare",
        )
        return dataset_stats
    logger.info(
        "DECOWAM Stage 2 normalizes state and action with the backbone's statistics (%s); "
        "--policy.stage2_normalization=dataset uses this dataset's.",
        described or "the dataset has none",
    )
    return {**(dataset_stats or {}), **theirs}
