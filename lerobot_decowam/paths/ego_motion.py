"""Ego-motion token: the current base velocity conditions every video token (paper Eq. basevel).

    h~_i = h_i + beta * B_v v0,   v0 = (vx, vy, wz) taken from the normalized state s0

`B_v` starts at zero so the untrained token leaves the video expert unchanged.
It has no loss of its own; the video flow-matching loss trains it.
"""

from __future__ import annotations

import torch
from torch import nn


class EgoMotionToken(nn.Module):
    """Maps `s0[:, base_indices]` (`[B, 3]`) to a per-sample video-token bias `[B, 1, hidden_dim]`."""

    def __init__(self, hidden_dim: int, base_indices: list[int], scale: float) -> None:
        super().__init__()
        self.base_indices = list(base_indices)
        self.scale = float(scale)
        self.proj = nn.Linear(len(self.base_indices), hidden_dim)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        velocity = state[:, self.base_indices].float()
        return (self.scale * self.proj(velocity)).unsqueeze(1)
