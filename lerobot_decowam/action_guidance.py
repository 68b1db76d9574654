"""Real-time chunking: steering a new action chunk toward what the robot is still executing.

While a chunk is computed the robot keeps executing the previous one, so the first
`inference_delay` actions of the new chunk are already fixed when it arrives. LeRobot's
`RTCProcessor` (the RTC paper's guidance) corrects each denoising step's velocity toward
the previous chunk's unexecuted actions, weighted from 1 over the delayed steps down to 0
at the execution horizon. `ChunkGuidance` applies it to DECOWAM's samplers: each step's
action velocity comes through `ChunkGuidance.flow`, in the cached action sampler and in
the joint sampler alike, so both keep returning the same actions.

FastWAM's flow matching and LeRobot's RTC share one convention: `sigma` runs from 1 (noise)
to 0 (actions), the velocity is `noise - actions`, and the clean estimate is
`x - sigma * velocity`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from lerobot.policies.rtc.modeling_rtc import RTCProcessor

ActionFlow = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class ChunkGuidance:
    """Guidance of one chunk `[B, K, A]` toward `prefix`, the previous chunk's unexecuted actions.

    `prefix` is `[B, T, A']` or `[T, A']` with `T <= K` and `A' <= A`, in the policy's
    normalized action units (what `predict_action_chunk` returned); steps past `T` and
    channels past `A'` are not guided, nor are `unguided_channels` (their velocity stays the
    model's). `inference_delay` actions of the prefix run while the chunk is computed;
    `execution_horizon` (at most the prefix's unpadded length) is where the guidance weight
    reaches 0, the processor's configured horizon when `None`.

    `lerobot-rollout`'s RTC engine pads a leftover shorter than its execution horizon with zero
    rows to that horizon, and LeRobot's processor, which ends the horizon at the leftover's end,
    then sees the padded length and would pull the chunk toward the zeros (the mean action, in
    normalized units). A real action is never exactly zero in every channel, so trailing
    all-zero rows are taken for that padding and the horizon ends before them.
    """

    processor: RTCProcessor
    prefix: torch.Tensor
    inference_delay: int
    execution_horizon: int | None = None
    unguided_channels: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.prefix.ndim == 2:
            self.prefix = self.prefix.unsqueeze(0)
        if self.prefix.ndim != 3:
            raise ValueError(f"`prev_chunk_left_over` must be [T, A] or [B, T, A], got {tuple(self.prefix.shape)}.")
        if int(self.inference_delay) != self.inference_delay or self.inference_delay < 0:
            raise ValueError(f"`inference_delay` must be a whole number of actions >= 0, got {self.inference_delay}.")
        horizon = (
            self.processor.rtc_config.execution_horizon if self.execution_horizon is None else self.execution_horizon
        )
        # A prefix shorter than the horizon has nothing to blend beyond its end.
        self.execution_horizon = min(int(horizon), unpadded_length(self.prefix))

    def flow(self, velocity: ActionFlow, actions: torch.Tensor, sigma: float) -> torch.Tensor:
        """The guided velocity at noise level `sigma` for `actions [B, K, A]`; `velocity` is the model's."""
        batch, horizon, width = actions.shape
        steps, channels = self.prefix.shape[1:]
        if self.prefix.shape[0] not in (1, batch) or steps > horizon or channels > width:
            raise ValueError(
                f"`prev_chunk_left_over` {tuple(self.prefix.shape)} does not fit a chunk of {tuple(actions.shape)}: "
                f"expected at most {horizon} steps of at most {width} channels, for 1 or {batch} samples."
            )
        unguided = list(self.unguided_channels)
        if any(channel >= width for channel in unguided):
            raise ValueError(f"`rtc_unguided_channels` {unguided} must be below the chunk's {width} action channels.")
        # Pad here rather than in the processor, in the chunk's dtype, and in float32 for the guidance
        # itself: the processor pads with float32 zeros and differentiates through its error term.
        prefix = torch.zeros((batch, horizon, width), dtype=torch.float32, device=actions.device)
        prefix[:, :steps, :channels] = self.prefix.to(device=actions.device, dtype=torch.float32)

        own: list[torch.Tensor] = []  # the model's velocity, which the processor computes once

        def model_velocity(x: torch.Tensor) -> torch.Tensor:
            with torch.no_grad():  # the processor's correction needs no gradient through the model
                own.append(velocity(x.to(actions.dtype)).float())
            return own[-1]

        guided = self.processor.denoise_step(
            x_t=actions.float(),
            prev_chunk_left_over=prefix,
            inference_delay=int(self.inference_delay),
            time=float(sigma),
            original_denoise_step_partial=model_velocity,
            execution_horizon=self.execution_horizon,
        )
        if unguided:  # the correction is per channel, so restoring the model's velocity undoes it there alone
            guided[..., unguided] = own[-1][..., unguided]
        return guided.to(actions.dtype)


def unpadded_length(prefix: torch.Tensor) -> int:
    """Steps of `prefix [B, T, A]` up to its last row that is not zero in every channel of every sample."""
    filled = prefix.ne(0).flatten(start_dim=2).any(dim=2).any(dim=0).nonzero()
    return int(filled[-1]) + 1 if len(filled) else 0


def plain_flow(velocity: ActionFlow, actions: torch.Tensor, sigma: float) -> torch.Tensor:
    """The model's own velocity: sampling without guidance."""
    del sigma
    return velocity(actions)
