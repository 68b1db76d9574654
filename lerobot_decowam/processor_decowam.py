"""Pre/post-processing for DECOWAM: FastWAM's pipelines (images pass through in [0, 1]).

Images must not be normalized with dataset statistics: the model maps [0, 1] to
the VAE's [-1, 1] itself, and mean/std image normalization silently breaks a
reloaded checkpoint. State and action use MEAN_STD: in Stage 1 with the dataset's
statistics, in Stage 2 by default with those its frozen backbone was trained with
(`backbone/normalization.py`).
"""

from __future__ import annotations

import torch
from lerobot.policies.fastwam.processor_fastwam import make_fastwam_pre_post_processors
from lerobot.processor import PolicyProcessorPipeline

from .backbone.normalization import stage2_statistics
from .configuration_decowam import DecowamConfig


def make_decowam_pre_post_processors(
    config: DecowamConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[PolicyProcessorPipeline, PolicyProcessorPipeline]:
    return make_fastwam_pre_post_processors(config, stage2_statistics(config, dataset_stats))
