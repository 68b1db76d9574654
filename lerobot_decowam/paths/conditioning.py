"""The enabled Stage-2 paths, computed once per sample from causal inputs only."""

from __future__ import annotations

import logging
from dataclasses import dataclass

import torch
from torch import nn

from .adapters import VideoAdapters
from .base_arm import BaseArmFactorization
from .ego_motion import EgoMotionToken
from .future_bottleneck import FutureBottleneck, latent_summary

logger = logging.getLogger(__name__)


@dataclass
class Conditioning:
    """What the paths add to the backbone for one batch, plus the latents their losses need.

    `video_token_bias [B, 1, Dv]` is added to every video token, `action_context_bias
    [B, 1, Da]` to every action-context token; `None` where no path contributes.
    """

    video_token_bias: torch.Tensor | None = None
    action_context_bias: torch.Tensor | None = None
    current_summary: torch.Tensor | None = None
    z_student: torch.Tensor | None = None
    z_base: torch.Tensor | None = None
    z_arm: torch.Tensor | None = None


class DecowamPaths(nn.Module):
    """Holds the enabled paths (`None` where switched off) and computes their conditioning and losses."""

    def __init__(
        self,
        config,
        video_hidden_dim: int,
        action_hidden_dim: int,
        latent_channels: int,
        num_layers: int,
    ) -> None:
        super().__init__()
        active = config.active_paths()
        if config.stage == 2 and not config.has_base and (config.use_base_arm or config.use_ego_motion):
            logger.info(
                "DECOWAM: no base channels (`base_indices=[]`): base/arm factorization and ego-motion token are off."
            )
        self.adapters = VideoAdapters(video_hidden_dim, config.adapter_dim, num_layers) if active["adapters"] else None
        self.future = (
            FutureBottleneck(
                latent_channels=latent_channels,
                state_dim=config.proprio_dim,
                action_horizon=config.action_horizon,
                action_dim=config.action_dim,
                context_dim=action_hidden_dim,
                latent_dim=config.future_latent_dim,
                hidden_dim=config.future_hidden_dim,
                context_scale=config.future_context_scale,
                lambda_act=config.q_lambda_act,
                lambda_dist=config.q_lambda_dist,
                lambda_geom=config.q_lambda_geom,
            )
            if active["future_bottleneck"]
            else None
        )
        self.base_arm = (
            BaseArmFactorization(
                context_dim=action_hidden_dim,
                factor_dim=config.factor_dim,
                hidden_dim=config.factor_hidden_dim,
                head_hidden_dim=config.factor_head_hidden_dim,
                action_horizon=config.action_horizon,
                base_indices=config.base_indices,
                arm_indices=config.arm_indices,
                context_scale=config.base_arm_context_scale,
                reversal_scale=config.gradient_reversal_scale,
            )
            if active["base_arm"]
            else None
        )
        self.ego = (
            EgoMotionToken(video_hidden_dim, config.base_indices, config.ego_motion_scale)
            if active["ego_motion"]
            else None
        )
        self.loss_q_weight = float(config.gamma_q * config.lambda_q)
        self.loss_ba_weight = float(config.gamma_ba * config.lambda_ba)

    @property
    def any_active(self) -> bool:
        return any(m is not None for m in (self.adapters, self.future, self.base_arm, self.ego))

    @property
    def needs_action_context(self) -> bool:
        return self.base_arm is not None

    def condition(
        self,
        first_latents: torch.Tensor,
        state: torch.Tensor | None,
        action_context: torch.Tensor | None,
        action_context_mask: torch.Tensor | None,
    ) -> Conditioning:
        """Conditioning from the current latent `e0 [B, C, 1, h, w]`, state `s0 [B, S]` and the
        embedded action context `u^a [B, L, Da]` (needed only by the base/arm path)."""
        cond = Conditioning()
        biases = []
        if self.future is not None:
            cond.current_summary = latent_summary(first_latents)
            cond.z_student = self.future.student_latent(cond.current_summary, state)
            biases.append(self.future.context_bias(cond.z_student))
        if self.base_arm is not None:
            cond.z_base, cond.z_arm = self.base_arm.latents(action_context, action_context_mask)
            biases.append(self.base_arm.context_bias(cond.z_base, cond.z_arm))
        if biases:
            cond.action_context_bias = torch.stack(biases).sum(dim=0)
        if self.ego is not None:
            cond.video_token_bias = self.ego(state)
        return cond

    def losses(
        self,
        cond: Conditioning,
        future_latents: torch.Tensor,
        state: torch.Tensor | None,
        actions: torch.Tensor,
        action_is_pad: torch.Tensor | None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """gamma_q lambda_q L_q + gamma_ba lambda_ba L_disent for this batch, and per-term metrics."""
        total = actions.new_zeros((), dtype=torch.float32)
        metrics: dict[str, float] = {}
        if self.future is not None:
            loss_q, q_metrics = self.future.loss(
                cond.z_student, cond.current_summary, latent_summary(future_latents), state, actions, action_is_pad
            )
            total = total + self.loss_q_weight * loss_q
            metrics["loss_q"] = self.loss_q_weight * loss_q.item()
            metrics.update(q_metrics)
        if self.base_arm is not None:
            loss_ba, ba_metrics = self.base_arm.loss(cond.z_base, cond.z_arm, actions, action_is_pad)
            total = total + self.loss_ba_weight * loss_ba
            metrics["loss_disent"] = self.loss_ba_weight * loss_ba.item()
            metrics.update(ba_metrics)
        return total, metrics
