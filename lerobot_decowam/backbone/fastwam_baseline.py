"""LeRobot's own `FastWAMPolicy` at a preset's size with offline frozen parts.

The baseline for benchmarks and a way to make LeRobot `fastwam` checkpoints
(valid DECOWAM Stage-2 backbones) without the Hub. Only the frozen VAE and text
encoder are swapped for the preset's seeded ones; everything else is FastWAM's.
"""

from __future__ import annotations

import torch
from lerobot.policies.fastwam.configuration_fastwam import FastWAMConfig
from lerobot.policies.fastwam.modeling_fastwam import FastWAMPolicy, _dtype_from_name
from lerobot.policies.fastwam.wan import ActionDiT, FastWAM, MoT, WanVideoDiT

from ..configuration_decowam import DecowamConfig
from .frozen_parts import build_text_encoder, build_tokenizer, build_vae


class OfflineFastWAMPolicy(FastWAMPolicy):
    """`FastWAMPolicy` whose frozen parts come from a DECOWAM preset instead of the Hub."""

    frozen_parts_from: DecowamConfig

    def _build_core_model(self, config: FastWAMConfig) -> FastWAM:
        parts = self.frozen_parts_from
        dtype = _dtype_from_name(config.torch_dtype)
        video, action = WanVideoDiT(**config.video_dit_config), ActionDiT(**config.action_dit_config)
        video, action = video.to(dtype=dtype), action.to(dtype=dtype)
        return FastWAM(
            video_expert=video,
            action_expert=action,
            mot=MoT({"video": video, "action": action}, mot_checkpoint_mixed_attn=config.mot_checkpoint_mixed_attn),
            vae=build_vae(parts.vae_kind, parts.vae_model_id, dtype, config.device),
            text_encoder=build_text_encoder(
                parts.text_encoder_kind,
                parts.text_encoder_model_id,
                dtype,
                config.device,
                text_dim=int(config.video_dit_config["text_dim"]),
            ),
            tokenizer=build_tokenizer(parts.text_encoder_kind, parts.tokenizer_model_id, parts.tokenizer_max_len),
            text_dim=int(config.video_dit_config["text_dim"]),
            proprio_dim=config.proprio_dim,
            device=config.device,
            torch_dtype=dtype,
        )


def fastwam_config_like(config: DecowamConfig) -> FastWAMConfig:
    """A LeRobot `FastWAMConfig` with the same backbone and interface as `config`."""
    return FastWAMConfig(
        action_dim=config.action_dim,
        proprio_dim=config.proprio_dim,
        action_horizon=config.action_horizon,
        n_action_steps=config.n_action_steps,
        num_video_frames=config.num_video_frames,
        action_video_freq_ratio=config.action_video_freq_ratio,
        image_size=tuple(config.image_size),
        video_dit_config=dict(config.video_dit_config),
        action_dit_config=dict(config.action_dit_config),
        tokenizer_max_len=config.tokenizer_max_len,
        prompt_template=config.prompt_template,
        torch_dtype=config.torch_dtype,
        base_model_id=None,
        device=config.device,
        input_features=dict(config.input_features),
        output_features=dict(config.output_features),
    )


def offline_fastwam_policy(config: DecowamConfig) -> OfflineFastWAMPolicy:
    policy_cls = type("OfflineFastWAMPolicy", (OfflineFastWAMPolicy,), {"frozen_parts_from": config})
    with torch.no_grad():
        return policy_cls(fastwam_config_like(config))
