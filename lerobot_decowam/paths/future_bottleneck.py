"""Action-equivalent future bottleneck (paper Eqs. vae_summary to quotient_geom).

A privileged teacher sees the current and future VAE summaries,
`z_t = q_t([c, f, s0])`; a causal student sees only the present,
`z_s = q_s([c, s0])`. Only the student conditions the action expert, as the
context bias `eta_q * B_q z_s`; the teacher and both reconstruction heads are
training-only and absent from a deployment load.
"""

from __future__ import annotations

import torch
from torch import nn

from .mlp import chunk_mse, mlp


def latent_summary(latents: torch.Tensor) -> torch.Tensor:
    """rho(e) = [mean(e), std(e)] per latent channel: `[B, C, T, H, W] -> [B, 2C]`."""
    flat = latents.float().flatten(2)
    return torch.cat([flat.mean(dim=2), flat.std(dim=2, unbiased=False)], dim=1)


def _pairwise_distances(x: torch.Tensor) -> torch.Tensor:
    # Not torch.cdist: its backward is NaN on the zero diagonal.
    diff = x.unsqueeze(1) - x.unsqueeze(0)
    return diff.pow(2).sum(dim=-1).clamp(min=1e-12).sqrt()


def _chunk_distances(actions: torch.Tensor, action_is_pad: torch.Tensor | None) -> torch.Tensor:
    """`[B, B]` distances between action chunks `[B, K, A]` over the steps recorded in both.

    A pair sharing fewer recorded steps is scaled to the full chunk (K / shared steps under
    the root), so padding neither shrinks nor enters its distance.
    """
    squared = (actions.unsqueeze(1) - actions.unsqueeze(0)).float().pow(2).sum(dim=-1)  # [B, B, K]
    if action_is_pad is None:
        return squared.sum(dim=-1).clamp(min=1e-12).sqrt()
    valid = (~action_is_pad).float()
    shared = valid.unsqueeze(1) * valid.unsqueeze(0)
    scale = actions.shape[1] / shared.sum(dim=-1).clamp(min=1.0)
    return ((squared * shared).sum(dim=-1) * scale).clamp(min=1e-12).sqrt()


def geometry_loss(
    z: torch.Tensor, actions: torch.Tensor, action_is_pad: torch.Tensor | None = None, eps: float = 1e-6
) -> torch.Tensor:
    """Pairwise-distance SmoothL1 between latent and action geometry (paper Eq. quotient_geom).

    `d_z^ij = |z_i - z_j| / tau_z`, `d_a^ij = |a_i - a_j| / tau_a` (over the steps both chunks
    recorded, `action_is_pad` `[B, K]`), each scale the batch median of its off-diagonal
    distances (held constant), and the loss is the mean SmoothL1 over the `B(B-1)` ordered
    pairs. Zero for `B < 2`.
    """
    batch = z.shape[0]
    if batch < 2:
        return z.sum() * 0.0
    off_diagonal = ~torch.eye(batch, dtype=torch.bool, device=z.device)
    d_z = _pairwise_distances(z.float())[off_diagonal]
    d_a = _chunk_distances(actions, action_is_pad)[off_diagonal]
    tau_z = d_z.detach().median().clamp(min=eps)
    tau_a = d_a.detach().median().clamp(min=eps)
    return nn.functional.smooth_l1_loss(d_z / tau_z, d_a / tau_a)


class FutureBottleneck(nn.Module):
    """Teacher/student future bottleneck over `d_q`-dimensional latents."""

    def __init__(
        self,
        latent_channels: int,
        state_dim: int,
        action_horizon: int,
        action_dim: int,
        context_dim: int,
        latent_dim: int,
        hidden_dim: int,
        context_scale: float,
        lambda_act: float,
        lambda_dist: float,
        lambda_geom: float,
    ) -> None:
        super().__init__()
        summary_dim = 2 * latent_channels
        chunk_dim = action_horizon * action_dim
        self.action_shape = (action_horizon, action_dim)
        self.student = mlp(summary_dim + state_dim, hidden_dim, latent_dim)
        self.teacher = mlp(2 * summary_dim + state_dim, hidden_dim, latent_dim)
        self.student_head = mlp(latent_dim, hidden_dim, chunk_dim)
        self.teacher_head = mlp(latent_dim, hidden_dim, chunk_dim)
        self.context_proj = nn.Linear(latent_dim, context_dim)
        nn.init.zeros_(self.context_proj.weight)
        nn.init.zeros_(self.context_proj.bias)
        self.context_scale = float(context_scale)
        self.lambda_act = float(lambda_act)
        self.lambda_dist = float(lambda_dist)
        self.lambda_geom = float(lambda_geom)

    def student_latent(self, current_summary: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """z_s from `c [B, 2C]` and `s0 [B, S]`: causal, used at deployment."""
        return self.student(torch.cat([current_summary, state.float()], dim=1))

    def context_bias(self, z_student: torch.Tensor) -> torch.Tensor:
        """eta_q * B_q z_s as a bias `[B, 1, context_dim]` on every action-context token."""
        return (self.context_scale * self.context_proj(z_student)).unsqueeze(1)

    def loss(
        self,
        z_student: torch.Tensor,
        current_summary: torch.Tensor,
        future_summary: torch.Tensor,
        state: torch.Tensor,
        actions: torch.Tensor,
        action_is_pad: torch.Tensor | None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """L_q = l_act * L_rec + l_dist * |z_s - sg(z_t)|^2 + l_geom * L_geom on a chunk `[B, K, A]`.

        Squared errors are means over elements, so the terms keep their scale across
        chunk lengths and latent sizes.
        """
        z_teacher = self.teacher(torch.cat([current_summary, future_summary, state.float()], dim=1))
        batch = actions.shape[0]
        rec_student = chunk_mse(self.student_head(z_student).view(batch, *self.action_shape), actions, action_is_pad)
        rec_teacher = chunk_mse(self.teacher_head(z_teacher).view(batch, *self.action_shape), actions, action_is_pad)
        distill = (z_student - z_teacher.detach()).pow(2).mean()
        geom = geometry_loss(z_teacher, actions, action_is_pad)
        loss = self.lambda_act * (rec_student + rec_teacher) + self.lambda_dist * distill + self.lambda_geom * geom
        metrics = {
            "q_rec_student": rec_student.item(),
            "q_rec_teacher": rec_teacher.item(),
            "q_distill": distill.item(),
            "q_geom": geom.item(),
        }
        return loss, metrics
