"""Training-time action conditioning: a chunk whose first actions are given, as executed.

Under latency the robot executes the first `d` actions of the previous chunk while the next
one is computed, so those `d` actions of the new chunk are fixed before it is sampled.
Real-time chunking's guidance (`action_guidance.py`) steers a model trained without that
knowledge toward them at every denoising step. A model trained with it is simply told: each
training chunk's first `d ~ U{0..max_delay}` actions enter the action expert clean (flow
timestep 0, per action token) and are left out of the loss, so it learns to plan the rest as
their continuation (Black et al., "Training-Time Action Conditioning for Efficient Real-Time
Chunking", 2025). At deployment the previous chunk's delayed actions are given the same way:
held at their values through every denoising step, at timestep 0, and returned unchanged.

`ActionPrefix` is that one mechanism for training and for both samplers; with nothing given
(`known` all 0) each of its methods returns its input, so the plain paths are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from lerobot.policies.fastwam.wan.model import sinusoidal_embedding_1d

from .action_guidance import unpadded_length


@dataclass
class ActionPrefix:
    """The first `known[b]` actions of each chunk `b`, given: `values [B or 1, T, A']`, `known [B]`.

    `values` is in the model's normalized action units at the data's width `A'` (at most the
    backbone's); the backbone's padding channels of a given action are zero, as in training.
    `known` is kept on the host.
    """

    values: torch.Tensor
    known: torch.Tensor
    # Read once, from the host: every sampler step asks, and reading a device tensor there would
    # wait for the device at each step.
    longest: int = field(init=False)
    _masks: dict = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.known = self.known.cpu()
        self.longest = int(self.known.max()) if self.known.numel() else 0

    @classmethod
    def none(cls, batch: int, device: torch.device | str) -> ActionPrefix:
        """Nothing given: the plain sampler."""
        return cls(torch.zeros((1, 0, 0), device=device), torch.zeros(batch, dtype=torch.long))

    @classmethod
    def sampled(cls, actions: torch.Tensor, max_delay: int, generator: torch.Generator | None = None) -> ActionPrefix:
        """Training: each chunk of `actions [B, K, A]` given its first `d ~ U{0..max_delay}` actions."""
        batch, horizon = actions.shape[:2]
        if not 0 <= max_delay < horizon:
            raise ValueError(f"`executed_prefix_max` must be in [0, {horizon}), got {max_delay}.")
        return cls(actions, torch.randint(0, max_delay + 1, (batch,), generator=generator))

    @classmethod
    def executed(cls, leftover: torch.Tensor, inference_delay: int, batch: int, limit: int) -> ActionPrefix:
        """Deployment: the first `inference_delay` of the previous chunk's unexecuted actions
        `leftover [T, A']` or `[B, T, A']`, at most `limit` (what training gave) and at most the
        leftover's unpadded length (`lerobot-rollout` pads it with zero rows)."""
        if leftover.ndim == 2:
            leftover = leftover.unsqueeze(0)
        if leftover.ndim != 3 or leftover.shape[0] not in (1, batch):
            raise ValueError(
                f"`prev_chunk_left_over` must be [T, A] or [B, T, A] for {batch} samples, got {tuple(leftover.shape)}."
            )
        if int(inference_delay) != inference_delay or inference_delay < 0:
            raise ValueError(f"`inference_delay` must be a whole number of actions >= 0, got {inference_delay}.")
        count = min(int(inference_delay), int(limit), unpadded_length(leftover))
        return cls(leftover, torch.full((batch,), count, dtype=torch.long))

    def mask(self, horizon: int, device: torch.device | str) -> torch.Tensor:
        """`[B, K]` on `device`: True where an action is given (built once per chunk length and device)."""
        key = (horizon, str(device))
        if key not in self._masks:
            given = torch.arange(horizon).unsqueeze(0) < self.known.unsqueeze(1)
            self._masks[key] = given.to(device)
        return self._masks[key]

    def start(self, actions: torch.Tensor) -> torch.Tensor:
        """`actions [B, K, A]` with the given ones in place (their padding channels at 0)."""
        if self.longest == 0:
            return actions
        batch, horizon, width = actions.shape
        steps, channels = self.values.shape[1:]
        if self.longest > min(steps, horizon) or channels > width:
            raise ValueError(
                f"{self.longest} given actions of {channels} channels do not fit {tuple(self.values.shape)} "
                f"in a chunk of {tuple(actions.shape)}."
            )
        given = torch.zeros_like(actions)
        given[:, : self.longest, :channels] = self.values[:, : self.longest].to(actions)
        return torch.where(self.mask(horizon, actions.device).unsqueeze(-1), given, actions)

    def timestep(self, timestep: torch.Tensor, horizon: int) -> torch.Tensor:
        """The action expert's timestep: `[B]` as given, or `[B, K]` with 0 (clean) on the given actions."""
        if self.longest == 0:
            return timestep
        per_token = timestep.reshape(-1, 1).expand(self.known.shape[0], horizon)
        return torch.where(self.mask(horizon, timestep.device), torch.zeros_like(per_token), per_token)

    def hold(self, flow: torch.Tensor) -> torch.Tensor:
        """`flow [B, K, A]` at 0 on the given actions, so that every sampler step keeps them."""
        if self.longest == 0:
            return flow
        return flow.masked_fill(self.mask(flow.shape[1], flow.device).unsqueeze(-1), 0.0)

    def loss_padding(self, action_is_pad: torch.Tensor | None, horizon: int) -> torch.Tensor | None:
        """The action loss's padding mask with the given actions added: the loss is on the rest."""
        if self.longest == 0:
            return action_is_pad
        if action_is_pad is None:
            return self.mask(horizon, self.values.device)
        return action_is_pad.to(torch.bool) | self.mask(horizon, action_is_pad.device)


def token_time_modulation(action_expert, timestep: torch.Tensor) -> torch.Tensor:
    """The action expert's modulation `[B, K, 6, D]` for a per-token `timestep [B, K]`: what its
    `pre_dit` computes from one timestep per sample, here for each token (FastWAM's MoT reads a
    4-D `t_mod` as one modulation per token)."""
    batch, horizon = timestep.shape
    dtype = action_expert.action_encoder.weight.dtype
    embedded = sinusoidal_embedding_1d(action_expert.freq_dim, timestep.reshape(-1)).to(dtype=dtype)
    modulation = action_expert.time_projection(action_expert.time_embedding(embedded))
    return modulation.unflatten(1, (6, action_expert.hidden_dim)).unflatten(0, (batch, horizon))
