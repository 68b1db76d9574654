"""Base/arm factorization of the action context (paper Eqs. dual_latents to disent).

Two 16-D factors are read from the pooled action context `u^a`:
`z_base = b(u^a)`, `z_arm = m(u^a)`, and condition the action expert as the
context bias `eta_ba * B_ba [z_base, z_arm]`. Direct heads regress each factor's
own action channels; cross heads regress the other factor's channels through a
gradient-reversal layer, so the encoders are pushed to drop what belongs to the
other factor while the heads still learn to predict it. Heads are training-only.
"""

from __future__ import annotations

import torch
from torch import nn

from .mlp import chunk_mse, mlp


class GradientReversal(torch.autograd.Function):
    """Identity forward; multiplies the incoming gradient by `-scale` on the way back."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, scale: float) -> torch.Tensor:
        ctx.scale = float(scale)
        return x.view_as(x)

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        return -ctx.scale * grad, None


def pooled_context(context: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Masked mean of context tokens: `[B, L, D]`, `[B, L]` -> `[B, D]`."""
    weights = mask.to(torch.float32).unsqueeze(-1)
    return (context.float() * weights).sum(dim=1) / weights.sum(dim=1).clamp(min=1.0)


class BaseArmFactorization(nn.Module):
    """Encoders, context projection and the four prediction heads of the factorization."""

    def __init__(
        self,
        context_dim: int,
        factor_dim: int,
        hidden_dim: int,
        head_hidden_dim: int,
        action_horizon: int,
        base_indices: list[int],
        arm_indices: list[int],
        context_scale: float,
        reversal_scale: float,
    ) -> None:
        super().__init__()
        self.base_indices = list(base_indices)
        self.arm_indices = list(arm_indices)
        self.horizon = int(action_horizon)
        base_out = action_horizon * len(self.base_indices)
        arm_out = action_horizon * len(self.arm_indices)
        self.base_encoder = mlp(context_dim, hidden_dim, factor_dim)
        self.arm_encoder = mlp(context_dim, hidden_dim, factor_dim)
        self.context_proj = nn.Linear(2 * factor_dim, context_dim)
        nn.init.zeros_(self.context_proj.weight)
        nn.init.zeros_(self.context_proj.bias)
        self.base_head = mlp(factor_dim, head_hidden_dim, base_out)
        self.arm_head = mlp(factor_dim, head_hidden_dim, arm_out)
        self.cross_base_head = mlp(factor_dim, head_hidden_dim, base_out)
        self.cross_arm_head = mlp(factor_dim, head_hidden_dim, arm_out)
        self.context_scale = float(context_scale)
        self.reversal_scale = float(reversal_scale)

    def latents(self, context: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(z_base, z_arm), each `[B, factor_dim]`, from the action context `[B, L, D]`."""
        pooled = pooled_context(context, mask)
        return self.base_encoder(pooled), self.arm_encoder(pooled)

    def context_bias(self, z_base: torch.Tensor, z_arm: torch.Tensor) -> torch.Tensor:
        """eta_ba * B_ba [z_base, z_arm] as a bias `[B, 1, context_dim]`."""
        return (self.context_scale * self.context_proj(torch.cat([z_base, z_arm], dim=1))).unsqueeze(1)

    def loss(
        self,
        z_base: torch.Tensor,
        z_arm: torch.Tensor,
        actions: torch.Tensor,
        action_is_pad: torch.Tensor | None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """L_disent on a chunk `[B, K, A]`: two direct terms plus two reversed cross terms."""
        batch = actions.shape[0]
        base_target = actions[:, :, self.base_indices]
        arm_target = actions[:, :, self.arm_indices]

        def regress(head: nn.Module, z: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
            return chunk_mse(head(z).view(batch, self.horizon, target.shape[2]), target, action_is_pad)

        base_direct = regress(self.base_head, z_base, base_target)
        arm_direct = regress(self.arm_head, z_arm, arm_target)
        base_cross = regress(self.cross_base_head, GradientReversal.apply(z_arm, self.reversal_scale), base_target)
        arm_cross = regress(self.cross_arm_head, GradientReversal.apply(z_base, self.reversal_scale), arm_target)
        metrics = {
            "ba_base": base_direct.item(),
            "ba_arm": arm_direct.item(),
            "ba_cross_base": base_cross.item(),
            "ba_cross_arm": arm_cross.item(),
        }
        return base_direct + arm_direct + base_cross + arm_cross, metrics
