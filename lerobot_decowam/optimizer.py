"""DECOWAM's optimizer preset: FastWAM's AdamW, stepped by PyTorch's fused kernel.

The unfused AdamW runs about ten small operations per parameter tensor on CPU; the `tiny`
preset's 247 tensors made the optimizer step a fifth of a training step (BENCHMARKS.md,
"Training steps per second with a latent cache"). The fused kernel computes the same update
(AdamW's arithmetic, to float rounding) in one pass over all tensors, on CPU and GPU alike.
Registered as the optimizer type `adamw_fused`, so a resumed run (`--resume=true`) reads it back
from its `train_config.json`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from lerobot.optim.optimizers import AdamWConfig, OptimizerConfig, OptimizerParams


@OptimizerConfig.register_subclass("adamw_fused")
@dataclass
class FusedAdamWConfig(AdamWConfig):
    """LeRobot's `AdamWConfig`, built with `torch.optim.AdamW(fused=True)`."""

    def build(self, params: OptimizerParams) -> torch.optim.Optimizer:
        kwargs = asdict(self)
        kwargs.pop("grad_clip_norm")
        return torch.optim.AdamW(params, fused=True, **kwargs)
