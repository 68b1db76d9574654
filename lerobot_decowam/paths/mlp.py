"""The small MLP and the masked chunk regression shared by the Stage-2 paths."""

from __future__ import annotations

import torch
from torch import nn


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """Two-layer SiLU MLP, `[*, in_dim] -> [*, out_dim]`."""
    return nn.Sequential(nn.Linear(in_dim, hidden_dim), nn.SiLU(), nn.Linear(hidden_dim, out_dim))


def chunk_mse(pred: torch.Tensor, target: torch.Tensor, is_pad: torch.Tensor | None) -> torch.Tensor:
    """Mean squared error over an action chunk `[B, K, D]`, ignoring padded steps (`is_pad [B, K]`)."""
    per_step = (pred.float() - target.float()).pow(2).mean(dim=2)
    if is_pad is None:
        return per_step.mean()
    valid = (~is_pad).to(per_step.dtype)
    return (per_step * valid).sum() / valid.sum().clamp(min=1.0)
