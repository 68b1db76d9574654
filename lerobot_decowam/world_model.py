"""DECOWAM's world model: LeRobot's `FastWAM` with the Stage-2 paths wired in one place.

Every forward pass, training or sampling, builds the expert states through
`_video_state` / `_action_state`, which add the paths' conditioning, and the
residual adapters act through one forward hook per `MoTLayer` that covers both
modes carrying video tokens (`joint` and `video_prefill`). Training, the joint
video+action sampler and the cached action sampler therefore compute the same
function. Both samplers are batched, unlike FastWAM's one-sample `infer_*`.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import torch
from lerobot.policies.fastwam.wan import FastWAM
from torch.nn import functional

from .action_guidance import ChunkGuidance, plain_flow
from .executed_prefix import ActionPrefix, token_time_modulation
from .paths import Conditioning, DecowamPaths


def _adapt_video_tokens(adapters, layer_index: int, module, args, kwargs, output):
    """Forward hook on `MoTLayer` `layer_index`: apply its adapter to the video tokens it emits."""
    mode = kwargs.get("mode")
    if mode == "joint":
        return {**output, "video": adapters(layer_index, output["video"])}
    if mode == "video_prefill":
        tokens, keys, values = output
        return adapters(layer_index, tokens), keys, values
    return output


class DecowamWorldModel(FastWAM):
    """FastWAM plus `paths` (a `DecowamPaths`; all paths `None` in Stage 1).

    The backbone's widths (`action_expert.action_dim`, `proprio_dim`) may exceed the data's
    (`action_channels`, `state_channels`): a pretrained backbone fixes them. Actions and states
    then enter and leave this class at the data's widths; the backbone sees them zero-padded
    (`_padded`), the action loss skips the padding, and the samplers hold it on its known path.
    """

    def __init__(
        self,
        *,
        paths: DecowamPaths,
        action_channels: int | None = None,
        state_channels: int | None = None,
        hidden_state_channels: Sequence[int] = (),
        state_dropout: float = 0.0,
        executed_prefix_max: int = 0,
        camera_views: int = 1,
        **fastwam_kwargs: Any,
    ) -> None:
        super().__init__(**fastwam_kwargs)
        self.camera_views = int(camera_views)
        self.hidden_state_channels = [int(i) for i in hidden_state_channels]
        self.state_dropout = float(state_dropout)
        self.executed_prefix_max = int(executed_prefix_max)
        self.paths = paths.to(self.device)
        self.action_channels = self.action_expert.action_dim if action_channels is None else int(action_channels)
        self.state_channels = self.proprio_dim if state_channels is None else int(state_channels)
        if self.action_channels > self.action_expert.action_dim:
            raise ValueError(
                f"{self.action_channels} action channels do not fit the backbone's {self.action_expert.action_dim}."
            )
        if self.state_channels is not None and self.proprio_dim is not None and self.state_channels > self.proprio_dim:
            raise ValueError(f"{self.state_channels} state channels do not fit the backbone's {self.proprio_dim}.")
        self._cached_latents: torch.Tensor | None = None
        self._action_step = self._action_flow  # `compile_action_step` replaces it
        if paths.adapters is not None:
            for index, layer in enumerate(self.mot.layers):
                layer.register_forward_hook(partial(_adapt_video_tokens, paths.adapters, index), with_kwargs=True)

    # ---- the one place the paths meet the backbone -------------------------------------------

    def condition(
        self,
        first_latents: torch.Tensor,
        state: torch.Tensor | None,
        context: torch.Tensor,
        context_mask: torch.Tensor,
    ) -> Conditioning:
        """Per-sample conditioning from causal inputs: `e0 [B, C, 1, h, w]`, `s0 [B, S]`, text+proprio context."""
        action_context = self.action_expert.text_embedding(context) if self.paths.needs_action_context else None
        return self.paths.condition(first_latents, state, action_context, context_mask)

    def _video_state(self, latents, timestep, context, context_mask, cond: Conditioning) -> dict[str, Any]:
        state = self.video_expert.pre_dit(
            x=latents,
            timestep=timestep,
            context=context,
            context_mask=context_mask,
            action=None,
            fuse_vae_embedding_in_latents=True,
        )
        if cond.video_token_bias is not None:
            state["tokens"] = state["tokens"] + cond.video_token_bias.to(state["tokens"].dtype)
        return state

    def _action_state(self, latents, timestep, context, context_mask, cond: Conditioning) -> dict[str, Any]:
        """The action expert's input state; `timestep` is `[B]`, or `[B, K]` per action token
        (0 on given actions, `executed_prefix.py`), the last token's being the chunk's own."""
        per_token = timestep.ndim == 2
        state = self.action_expert.pre_dit(
            action_tokens=latents,
            timestep=timestep[:, -1] if per_token else timestep,
            context=context,
            context_mask=context_mask,
        )
        if per_token:
            state["t_mod"] = token_time_modulation(self.action_expert, timestep)
        if cond.action_context_bias is not None:
            state["context"] = state["context"] + cond.action_context_bias.to(state["context"].dtype)
        return state

    def _attention_mask(self, video_state: dict[str, Any], action_seq_len: int) -> torch.Tensor:
        return self._build_mot_attention_mask(
            video_seq_len=video_state["tokens"].shape[1],
            action_seq_len=action_seq_len,
            video_tokens_per_frame=int(video_state["meta"]["tokens_per_frame"]),
            device=video_state["tokens"].device,
        )

    def _joint(self, video_state: dict[str, Any], action_state: dict[str, Any]) -> tuple[torch.Tensor, torch.Tensor]:
        """One joint MoT pass: `(video flow [B, C, T, h, w], action flow [B, K, A])`."""
        tokens = self.mot(
            embeds_all={"video": video_state["tokens"], "action": action_state["tokens"]},
            attention_mask=self._attention_mask(video_state, action_state["tokens"].shape[1]),
            freqs_all={"video": video_state["freqs"], "action": action_state["freqs"]},
            context_all={
                name: {"context": s["context"], "mask": s["context_mask"]}
                for name, s in (("video", video_state), ("action", action_state))
            },
            t_mod_all={"video": video_state["t_mod"], "action": action_state["t_mod"]},
        )
        return (
            self.video_expert.post_dit(tokens["video"], video_state),
            self.action_expert.post_dit(tokens["action"], action_state),
        )

    # FastWAM's one-sample samplers build the expert states without the paths: refuse them.
    def infer_action(self, *args: Any, **kwargs: Any):
        raise NotImplementedError("DECOWAM samples actions with `sample_actions`; `infer_action` bypasses its paths.")

    def infer_joint(self, *args: Any, **kwargs: Any):
        raise NotImplementedError(
            "DECOWAM samples video and actions with `sample_joint`; `infer_joint` bypasses its paths."
        )

    infer = infer_joint

    # ---- training -----------------------------------------------------------------------------

    def build_inputs(self, sample: dict[str, Any], tiled: bool = False) -> dict[str, Any]:
        """FastWAM's training inputs; `sample["video_latents"]` (a latent cache's) replaces encoding the video."""
        cached = sample.get("video_latents")
        if cached is None:
            return super().build_inputs(sample, tiled=tiled)
        self._cached_latents = cached.to(device=self.device, dtype=self.torch_dtype)
        try:
            return super().build_inputs(sample, tiled=tiled)
        finally:
            self._cached_latents = None

    def _encode_video_latents(self, video_tensor, *args, **kwargs):
        """Latents `[B, C, T', h, w]` of `video_tensor [B, 3, T, H, W]`, each of `camera_views`
        side-by-side cameras encoded on its own where there are several."""
        if self._cached_latents is not None:
            return self._cached_latents
        if self.camera_views == 1:
            return super()._encode_video_latents(video_tensor, *args, **kwargs)
        views = video_tensor.chunk(self.camera_views, dim=-1)
        return torch.cat([super(DecowamWorldModel, self)._encode_video_latents(v, *args, **kwargs) for v in views], -1)

    def _decode_video(self, latents: torch.Tensor) -> torch.Tensor:
        """Frames `[B, 3, T, H, W]` in [-1, 1] of `latents`, each camera's decoded as it was encoded."""
        views = latents.chunk(self.camera_views, dim=-1)
        return torch.cat([self.vae.decode(view) for view in views], dim=-1)

    # ---- data narrower than the backbone ------------------------------------------------------

    @staticmethod
    def _padded(tensor: torch.Tensor | None, width: int | None) -> torch.Tensor | None:
        """`tensor [..., w]` with zero channels appended up to `width` (the backbone's)."""
        if tensor is None or width is None or tensor.shape[-1] >= width:
            return tensor
        return functional.pad(tensor, (0, width - tensor.shape[-1]))

    def _known_padding(self, flow: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """`flow [B, K, A]` with the padding channels' velocity set to its exact value.

        Training noises the padding's zeros like any channel, x_sigma = sigma * noise, whose
        velocity is `noise` itself: holding the padding on that path keeps the real channels'
        inputs as training saw them, and the padding ends at zero.
        """
        if self.action_channels == flow.shape[-1]:
            return flow
        flow = flow.clone()
        flow[..., self.action_channels :] = noise[..., self.action_channels :]
        return flow

    def _compute_training_action_loss(self, inputs, pred_action, target_action, timestep_action):
        # The padding carries no action: FastWAM's mean over channels would dilute the real ones by it.
        channels = self.action_channels
        return super()._compute_training_action_loss(
            inputs, pred_action[..., :channels], target_action[..., :channels], timestep_action
        )

    def training_loss(self, sample: dict[str, Any], tiled: bool = False) -> tuple[torch.Tensor, dict[str, float]]:
        """lambda_v L_video + lambda_a L_action (+ the paths' losses), with every term in the metrics.

        `sample["action"]` and `sample["proprio"]` are at the data's widths.
        """
        state = _current_state(sample.get("proprio"))
        sample = {
            **sample,
            "action": self._padded(sample.get("action"), self.action_expert.action_dim),
            "proprio": self._padded(self._backbone_state(sample.get("proprio")), self.proprio_dim),
        }
        inputs = self.build_inputs(sample, tiled=tiled)
        targets = self._sample_training_targets(inputs)
        latents = inputs["input_latents"]
        horizon = inputs["action"].shape[1]
        prefix = (
            ActionPrefix.sampled(inputs["action"], self.executed_prefix_max)
            if self.executed_prefix_max
            else ActionPrefix.none(latents.shape[0], self.device)
        )
        cond = self.condition(latents[:, :, :1], state, inputs["context"], inputs["context_mask"])
        video_state = self._video_state(
            targets["latents"], targets["timestep_video"], inputs["context"], inputs["context_mask"], cond
        )
        action_state = self._action_state(
            prefix.start(targets["noisy_action"]),
            prefix.timestep(targets["timestep_action"], horizon),
            inputs["context"],
            inputs["context_mask"],
            cond,
        )
        pred_video, pred_action = self._joint(video_state, action_state)
        loss_video = self._compute_training_video_loss(
            inputs, pred_video, targets["target_video"], targets["timestep_video"]
        )
        action_inputs = {**inputs, "action_is_pad": prefix.loss_padding(inputs["action_is_pad"], horizon)}
        loss_action = self._compute_training_action_loss(
            action_inputs, pred_action, targets["target_action"], targets["timestep_action"]
        )
        total = self.loss_lambda_video * loss_video + self.loss_lambda_action * loss_action
        metrics = {
            "loss_video": self.loss_lambda_video * loss_video.item(),
            "loss_action": self.loss_lambda_action * loss_action.item(),
        }
        if self.paths.future is not None or self.paths.base_arm is not None:
            actions = inputs["action"][..., : self.action_channels]
            aux, aux_metrics = self.paths.losses(cond, latents[:, :, 1:], state, actions, inputs["action_is_pad"])
            total = total + aux
            metrics.update(aux_metrics)
        return total, metrics

    def _backbone_state(self, state: torch.Tensor | None) -> torch.Tensor | None:
        """The state `[B, (T,) D]` as the backbone reads it: `hidden_state_channels` at 0 and, in
        training, a `state_dropout` fraction of the samples at 0 throughout."""
        dropout = self.state_dropout if self.training else 0.0
        if state is None or not (self.hidden_state_channels or dropout):
            return state
        state = state.clone()
        state[..., self.hidden_state_channels] = 0
        if dropout:
            seen = torch.rand(state.shape[0], device=state.device) >= dropout
            state = state * seen.view(-1, *([1] * (state.ndim - 1))).to(state.dtype)
        return state

    # ---- sampling -----------------------------------------------------------------------------

    def _prepare(self, image: torch.Tensor, context, context_mask, state):
        """Encode `image [B, 3, H, W]` in [0, 1] and build context and conditioning for a batch."""
        if self.video_expert.video_attention_mask_mode != "first_frame_causal":
            # Prefilling the first frame alone, and the actions' causality, both assume it.
            raise ValueError(
                "DECOWAM's samplers need the video expert's `first_frame_causal` attention mode, "
                f"got {self.video_expert.video_attention_mask_mode!r}."
            )
        if image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"`image` must be [B, 3, H, W], got {tuple(image.shape)}.")
        if image.shape[-2] % 16 or image.shape[-1] % 16:
            raise ValueError(f"`image` height and width must be multiples of 16, got {tuple(image.shape[-2:])}.")
        image = image.to(device=self.device, dtype=self.torch_dtype)
        first_latents = self._encode_video_latents(image.unsqueeze(2))
        context = context.to(device=self.device, dtype=self.torch_dtype)
        context_mask = context_mask.to(device=self.device, dtype=torch.bool)
        if state is not None:
            state = state.to(device=self.device, dtype=self.torch_dtype)
            padded = self._padded(self._backbone_state(state), self.proprio_dim)
            context, context_mask = self._append_proprio_to_context(context, context_mask, padded)
        elif self.proprio_encoder is not None:
            raise ValueError("This model was trained with proprio: `observation.state` is required.")
        cond = self.condition(first_latents, state, context, context_mask)
        return first_latents, context, context_mask, cond

    def _noise(self, shape: tuple[int, ...], seed: int | None, rand_device: str) -> torch.Tensor:
        generator = None if seed is None else torch.Generator(device=rand_device).manual_seed(int(seed))
        noise = torch.randn(shape, generator=generator, device=rand_device, dtype=torch.float32)
        return noise.to(device=self.device, dtype=self.torch_dtype)

    def _schedule(self, scheduler, num_steps: int, sigma_shift: float | None, dtype: torch.dtype):
        return scheduler.build_inference_schedule(
            num_inference_steps=num_steps, device=self.device, dtype=dtype, shift_override=sigma_shift
        )

    @torch.no_grad()
    def sample_actions(
        self,
        image: torch.Tensor,
        context: torch.Tensor,
        context_mask: torch.Tensor,
        state: torch.Tensor | None,
        action_horizon: int,
        num_inference_steps: int = 10,
        sigma_shift: float | None = None,
        seed: int | None = None,
        rand_device: str = "cpu",
        guidance: ChunkGuidance | None = None,
        action_noise_scale: float = 1.0,
        prefix: ActionPrefix | None = None,
    ) -> torch.Tensor:
        """Batched action chunk `[B, K, A]` at the data's width: one cached pass over the first frame, then
        action-only steps.

        With `guidance`, each step's action velocity is steered toward the previous chunk (RTC);
        with `prefix`, the chunk's first actions are given and returned as they are (a model
        trained with `executed_prefix_max`). `action_noise_scale` scales the Gaussian noise the
        chunk is denoised from (0: deterministic).
        """
        first_latents, context, context_mask, cond = self._prepare(image, context, context_mask, state)
        batch = first_latents.shape[0]
        zeros = torch.zeros((batch,), dtype=first_latents.dtype, device=self.device)
        video_state = self._video_state(first_latents, zeros, context, context_mask, cond)
        video_seq_len = int(video_state["tokens"].shape[1])
        attention_mask = self._attention_mask(video_state, action_horizon)
        kv_cache = self.mot.prefill_video_cache(
            video_tokens=video_state["tokens"],
            video_freqs=video_state["freqs"],
            video_t_mod=video_state["t_mod"],
            video_context_payload={"context": video_state["context"], "mask": video_state["context_mask"]},
            video_attention_mask=attention_mask[:video_seq_len, :video_seq_len],
        )
        actions = self._noise((batch, action_horizon, self.action_expert.action_dim), seed, rand_device)
        actions = actions * action_noise_scale
        noise = actions
        prefix = ActionPrefix.none(batch, self.device) if prefix is None else prefix
        actions = prefix.start(actions)
        timesteps, deltas = self._schedule(self.infer_action_scheduler, num_inference_steps, sigma_shift, actions.dtype)
        guided = plain_flow if guidance is None else guidance.flow
        for step_t, delta in zip(timesteps, deltas, strict=True):

            def velocity(x: torch.Tensor, step_t: torch.Tensor = step_t) -> torch.Tensor:
                timestep = prefix.timestep(step_t.expand(batch), action_horizon)
                return self._action_step(
                    x, timestep, context, context_mask, cond, kv_cache, attention_mask, video_seq_len
                )

            flow = guided(velocity, actions, self._sigma(self.infer_action_scheduler, step_t))
            flow = prefix.hold(self._known_padding(flow, noise))
            actions = self.infer_action_scheduler.step(flow, delta, actions)
        return actions[..., : self.action_channels].float()

    def _action_flow(self, actions, timestep, context, context_mask, cond, kv_cache, attention_mask, video_seq_len):
        """The action velocity `[B, K, A]` of one cached step: the part of `sample_actions` run every step."""
        action_state = self._action_state(actions, timestep, context, context_mask, cond)
        tokens = self.mot.forward_action_with_video_cache(
            action_tokens=action_state["tokens"],
            action_freqs=action_state["freqs"],
            action_t_mod=action_state["t_mod"],
            action_context_payload={"context": action_state["context"], "mask": action_state["context_mask"]},
            video_kv_cache=kv_cache,
            attention_mask=attention_mask,
            video_seq_len=video_seq_len,
        )
        return self.action_expert.post_dit(tokens, action_state)

    def compile_action_step(self, backend: str = "inductor", mode: str = "default") -> None:
        """Run each denoising step of `sample_actions` through `torch.compile` (compiled at its first call)."""
        self._action_step = torch.compile(self._action_flow, backend=backend, mode=mode, dynamic=False)

    @staticmethod
    def _sigma(scheduler, timestep: torch.Tensor) -> float:
        """The noise level in [0, 1] of a scheduler timestep (FastWAM's timesteps are sigma x 1000)."""
        return float(timestep) / float(scheduler.num_train_timesteps)

    @torch.no_grad()
    def sample_joint(
        self,
        image: torch.Tensor,
        context: torch.Tensor,
        context_mask: torch.Tensor,
        state: torch.Tensor | None,
        action_horizon: int,
        num_video_frames: int,
        num_inference_steps: int = 10,
        sigma_shift: float | None = None,
        seed: int | None = None,
        rand_device: str = "cpu",
        guidance: ChunkGuidance | None = None,
        action_noise_scale: float = 1.0,
        prefix: ActionPrefix | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Batched joint sampling: `(frames [B, T, 3, H, W] in [0, 1], actions [B, K, A])`.

        Action noise is drawn exactly as in `sample_actions`, and `guidance` and `prefix` act on
        the actions the same way, so with the same seed both samplers return the same actions
        (the action tokens see only the first frame).
        """
        first_latents, context, context_mask, cond = self._prepare(image, context, context_mask, state)
        batch, channels, _, height, width = first_latents.shape
        latent_frames = (num_video_frames - 1) // int(self.vae.temporal_downsample_factor) + 1
        actions = self._noise((batch, action_horizon, self.action_expert.action_dim), seed, rand_device)
        actions = actions * action_noise_scale
        noise = actions
        prefix = ActionPrefix.none(batch, self.device) if prefix is None else prefix
        actions = prefix.start(actions)
        # Its own stream: drawing it from `seed` too would repeat the action noise in its first values.
        video_seed = None if seed is None else seed + 1
        video = self._noise((batch, channels, latent_frames, height, width), video_seed, rand_device)
        video[:, :, :1] = first_latents
        video_steps = self._schedule(self.infer_video_scheduler, num_inference_steps, sigma_shift, video.dtype)
        action_steps = self._schedule(self.infer_action_scheduler, num_inference_steps, sigma_shift, actions.dtype)
        guided = plain_flow if guidance is None else guidance.flow
        for t_video, d_video, t_action, d_action in zip(*video_steps, *action_steps, strict=True):
            video_state = self._video_state(video, t_video.expand(batch), context, context_mask, cond)
            flows: dict[str, torch.Tensor] = {}

            def velocity(x: torch.Tensor, t_action=t_action, video_state=video_state, flows=flows) -> torch.Tensor:
                timestep = prefix.timestep(t_action.expand(batch), action_horizon)
                action_state = self._action_state(x, timestep, context, context_mask, cond)
                flows["video"], action_flow = self._joint(video_state, action_state)
                return action_flow

            flow_action = guided(velocity, actions, self._sigma(self.infer_action_scheduler, t_action))
            video = self.infer_video_scheduler.step(flows["video"], d_video, video)
            flow_action = prefix.hold(self._known_padding(flow_action, noise))
            actions = self.infer_action_scheduler.step(flow_action, d_action, actions)
            video[:, :, :1] = first_latents
        frames = self._decode_video(video).float()  # [B, 3, T, H, W] in [-1, 1]
        frames = ((frames + 1.0) / 2.0).clamp(0.0, 1.0).permute(0, 2, 1, 3, 4)
        return frames, actions[..., : self.action_channels].float()


def _current_state(proprio: torch.Tensor | None) -> torch.Tensor | None:
    """s0 `[B, D]` from a training proprio `[B, T, D]` (LeRobot loads every observation with its deltas)."""
    if proprio is None:
        return None
    return proprio[:, 0] if proprio.ndim == 3 else proprio
