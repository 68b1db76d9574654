"""Backbone presets: the experts' sizes and the frozen parts each preset builds.

A preset is configuration, not a code fork: `DecowamConfig` fills every field the
user left unset from the chosen preset, and the saved config then carries the
resolved values, so a checkpoint reloads identically without the preset table.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any

from lerobot.policies.fastwam.configuration_fastwam import (
    FASTWAM_BASE_MODEL_ID,
    default_action_dit_config,
    default_video_dit_config,
)


@dataclass(frozen=True)
class Preset:
    """Sizes and frozen-part recipes of one backbone preset.

    `vae` and `text_encoder` name how the frozen parts are built: `"pretrained"`
    loads weights from `vae_model_id` / `text_encoder_model_id` (a Hub id or a local
    copy: Wan2.2's VAE and UMT5-XXL for `paper`, or a VAE fitted with
    `decowam-fit-vae`), `"tiny"` builds small, seeded, randomly initialised parts offline.
    """

    name: str
    video_dit: dict[str, Any]
    action_dit: dict[str, Any]
    image_size: tuple[int, int]
    vae: str
    text_encoder: str
    tokenizer_max_len: int
    prompt_template: str
    torch_dtype: str
    base_model_id: str | None
    extra: dict[str, Any] = field(default_factory=dict)


PAPER_PROMPT = "A video recorded from a robot's point of view executing the following instruction: {task}"


def _paper(action_dim: int) -> Preset:
    return Preset(
        name="paper",
        video_dit=default_video_dit_config(action_dim),
        action_dit=default_action_dit_config(action_dim),
        image_size=(320, 384),
        vae="pretrained",
        text_encoder="pretrained",
        tokenizer_max_len=128,
        prompt_template=PAPER_PROMPT,
        torch_dtype="bfloat16",
        base_model_id=FASTWAM_BASE_MODEL_ID,
    )


def _tiny(action_dim: int) -> Preset:
    video = default_video_dit_config(action_dim)
    video.update(hidden_dim=128, ffn_dim=256, freq_dim=64, text_dim=64, num_heads=4, attn_head_dim=32, num_layers=4)
    action = default_action_dit_config(action_dim)
    action.update(hidden_dim=64, ffn_dim=128, freq_dim=64, text_dim=64, num_heads=4, attn_head_dim=32, num_layers=4)
    return Preset(
        name="tiny",
        video_dit=video,
        action_dit=action,
        image_size=(64, 64),
        vae="tiny",
        text_encoder="tiny",
        # The tiny text encoder reads bytes, so the long paper template would crowd out the task.
        tokenizer_max_len=48,
        prompt_template="{task}",
        torch_dtype="float32",
        base_model_id=None,
    )


def _small(action_dim: int) -> Preset:
    """A CPU-trainable step up from `tiny`: wider experts at 96x128."""
    preset = _tiny(action_dim)
    video = dict(preset.video_dit, hidden_dim=256, ffn_dim=512, num_heads=8, num_layers=6)
    action = dict(preset.action_dit, hidden_dim=128, ffn_dim=256, num_heads=8, num_layers=6)
    return Preset(
        **{**preset.__dict__, "name": "small", "video_dit": video, "action_dit": action, "image_size": (96, 128)}
    )


_PRESETS = {"paper": _paper, "tiny": _tiny, "small": _small}


def preset_names() -> list[str]:
    return sorted(_PRESETS)


def get_preset(name: str, action_dim: int) -> Preset:
    """Return the preset `name` sized for `action_dim` action channels."""
    if name not in _PRESETS:
        raise ValueError(f"`preset` must be one of {preset_names()}, got {name!r}.")
    return copy.deepcopy(_PRESETS[name](action_dim))
