"""Parameter counts of a preset, built on the meta device (no weights, no downloads)."""

from __future__ import annotations

import torch
from lerobot.policies.fastwam.wan import ActionDiT, MoT, WanVideoDiT

from .backbone.frozen_parts import WAN22_VAE_ARCHITECTURE
from .configuration_decowam import DecowamConfig
from .paths import DecowamPaths

TINY_VAE_ARCHITECTURE = {
    **WAN22_VAE_ARCHITECTURE,
    "base_dim": 16,
    "decoder_base_dim": None,
    "dim_mult": [1, 2, 2, 2],
    "num_res_blocks": 1,
}


def _count(module: torch.nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())


def _expert_count(expert: torch.nn.Module) -> int:
    # MoT re-parents each expert's blocks into its layers and keeps them as a plain list.
    return _count(expert) + sum(_count(block) for block in expert.blocks)


def parameter_table(preset: str = "paper", **config_overrides) -> dict[str, float]:
    """Millions of parameters of FastWAM and DECOWAM at `preset` (text encoder excluded, as in the paper).

    FastWAM trains its two experts and the proprio encoder and freezes the VAE;
    DECOWAM Stage 2 freezes all of that and trains only its paths.
    """
    config = DecowamConfig(preset=preset, stage=2, backbone_embedded=True, device="cpu", **config_overrides)
    from diffusers import AutoencoderKLWan

    with torch.device("meta"):
        video = WanVideoDiT(**config.video_dit_config)
        action = ActionDiT(**config.action_dit_config)
        mot = MoT(mixtures={"video": video, "action": action}, mot_checkpoint_mixed_attn=False)
        proprio = (
            0 if config.proprio_dim is None else (config.proprio_dim + 1) * int(config.video_dit_config["text_dim"])
        )
        vae_arch = TINY_VAE_ARCHITECTURE if config.vae_kind == "tiny" else WAN22_VAE_ARCHITECTURE
        vae = _count(AutoencoderKLWan(**vae_arch))
        paths = DecowamPaths(
            config,
            video_hidden_dim=int(config.video_dit_config["hidden_dim"]),
            action_hidden_dim=int(config.action_dit_config["hidden_dim"]),
            latent_channels=48,
            num_layers=int(config.video_dit_config["num_layers"]),
        )
    per_path = {name: _count(module) for name, module in paths.named_children()}
    fastwam_trainable = _count(mot) + proprio
    fastwam_total = fastwam_trainable + vae
    decowam_trainable = sum(per_path.values())
    table = {
        "preset": preset,
        "video_expert_m": _expert_count(video) / 1e6,
        "action_expert_m": _expert_count(action) / 1e6,
        "proprio_encoder_m": proprio / 1e6,
        "vae_m": vae / 1e6,
        "fastwam_total_m": fastwam_total / 1e6,
        "fastwam_trainable_m": fastwam_trainable / 1e6,
        "decowam_total_m": (fastwam_total + decowam_trainable) / 1e6,
        "decowam_trainable_m": decowam_trainable / 1e6,
    }
    table.update({f"path_{name}_m": count / 1e6 for name, count in per_path.items()})
    return table
