"""Residual adapters after every frozen video block (paper Eq. adapter).

    h+ = h + alpha_l * W_up(SiLU(W_down(LN(h))))

`W_up` starts at zero, so an untrained adapter is the identity and Stage 2 starts
exactly at the Stage-1 function; `alpha_l` starts at one so the first step
already moves `W_up`. The adapters have no loss of their own: they are trained
by the flow-matching losses.
"""

from __future__ import annotations

import torch
from torch import nn


class ResidualAdapter(nn.Module):
    """Bottleneck residual MLP over tokens `[B, N, hidden_dim]`, shape-preserving."""

    def __init__(self, hidden_dim: int, bottleneck_dim: int) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(hidden_dim)
        self.down = nn.Linear(hidden_dim, bottleneck_dim)
        self.up = nn.Linear(bottleneck_dim, hidden_dim)
        self.alpha = nn.Parameter(torch.ones(()))
        nn.init.zeros_(self.up.weight)
        nn.init.zeros_(self.up.bias)

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        # The adapter trains in fp32 even when the frozen backbone runs in bf16.
        x = h.float()
        delta = self.up(nn.functional.silu(self.down(self.norm(x))))
        return (x + self.alpha * delta).to(h.dtype)


class VideoAdapters(nn.Module):
    """One `ResidualAdapter` per video block, applied to that block's output tokens."""

    def __init__(self, hidden_dim: int, bottleneck_dim: int, num_layers: int) -> None:
        super().__init__()
        self.layers = nn.ModuleList(ResidualAdapter(hidden_dim, bottleneck_dim) for _ in range(num_layers))

    def forward(self, layer_index: int, h: torch.Tensor) -> torch.Tensor:
        return self.layers[layer_index](h)
