"""Verifiable references to a Stage-1 backbone and loading it into a Stage-2 model.

A Stage-2 checkpoint stores only its trained paths plus `backbone_path`,
`backbone_revision` and `backbone_sha256` (of the backbone's `model.safetensors`);
every load re-reads the backbone and refuses one whose hash differs.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from safetensors import SafetensorError, safe_open

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
# The saved preprocessor and its normalizer statistics, which Stage 2 normalizes with.
PREPROCESSOR_FILES = "policy_preprocessor*"
BACKBONE_TYPES = ("decowam", "fastwam")
# Architecture fields a backbone must share with the Stage-2 config that loads it (the model's
# widths are the backbone's by construction: `DecowamConfig.adopt_backbone_widths`).
ARCHITECTURE_FIELDS = ("video_dit_config", "action_dit_config")
# The data's widths: those of the backbone's own statistics, which Stage 2 normalizes with by default.
DATA_WIDTH_FIELDS = ("action_dim", "proprio_dim")
# The frozen parts a DECOWAM backbone was trained with; Stage 2 must see the same latents and contexts.
FROZEN_PART_FIELDS = ("vae_kind", "vae_model_id", "text_encoder_kind", "text_encoder_model_id", "tokenizer_max_len")
# What the backbone was trained to read and predict; Stage 2 must feed and supervise it the same way.
INTERFACE_FIELDS = {
    "image_size": "the camera frames it encodes",
    "encode_cameras_separately": "whether it encodes each camera's frames on their own",
    "prompt_template": "the instruction text it was conditioned on",
    "num_video_frames": "the video window it predicts",
    "action_video_freq_ratio": "the frames per action it predicts",
    "action_horizon": "the action chunk it predicts",
    "hidden_state_indices": "the state channels it never read",
}
# What a backbone config without the field (LeRobot's FastWAM, older DECOWAM) was trained with.
_ABSENT_MEANS = {"hidden_state_indices": [], "encode_cameras_separately": False}
_EXPERT_KEYS = ("hidden_dim", "ffn_dim", "num_heads", "attn_head_dim", "num_layers", "text_dim", "in_dim", "patch_size")


def resolve_backbone_dir(path_or_id: str, revision: str | None) -> tuple[Path, str | None]:
    """A local Stage-1 checkpoint directory, or a Hub id downloaded at `revision`; returns (dir, revision)."""
    path = Path(path_or_id).expanduser()
    if path.is_dir():
        return path, revision
    if path.suffix or path_or_id.startswith((".", "/", "~")) or path_or_id.count("/") != 1:
        raise FileNotFoundError(
            f"Backbone {path_or_id!r} is neither a local checkpoint directory nor a Hub id 'owner/name'."
        )
    from huggingface_hub import snapshot_download

    patterns = [CONFIG_FILE, WEIGHTS_FILE, PREPROCESSOR_FILES]
    local = Path(snapshot_download(repo_id=path_or_id, revision=revision, allow_patterns=patterns))
    # The Hub cache names each snapshot folder after the commit it resolved to.
    return local, local.name


def read_backbone_config(backbone_dir: Path) -> dict:
    config_path = backbone_dir / CONFIG_FILE
    if not config_path.exists():
        raise FileNotFoundError(f"Backbone {backbone_dir} has no {CONFIG_FILE}; expected a LeRobot policy checkpoint.")
    try:
        config = json.loads(config_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"Backbone config {config_path} is not valid JSON ({exc.msg} at line {exc.lineno}).") from exc
    if config.get("type") not in BACKBONE_TYPES:
        raise ValueError(
            f"Backbone {backbone_dir} is a {config.get('type')!r} checkpoint; expected one of {BACKBONE_TYPES}."
        )
    if config.get("type") == "decowam" and config.get("stage", 1) != 1 and not config.get("backbone_embedded", False):
        raise ValueError(
            f"Backbone {backbone_dir} is a Stage-2 checkpoint without backbone weights; point at its Stage-1 backbone."
        )
    return config


def check_architecture(backbone_config: dict, config) -> None:
    """Raise naming the first architecture field where the backbone and `config` differ."""
    for name in ARCHITECTURE_FIELDS:
        theirs, ours = backbone_config.get(name), getattr(config, name)
        if isinstance(ours, dict):
            for key in _EXPERT_KEYS:
                a, b = (theirs or {}).get(key), ours.get(key)
                if _normalize(a) != _normalize(b):
                    raise ValueError(
                        f"Backbone has {name}.{key}={a}, but this config has {b}; use the backbone's preset and "
                        f"sizes (--policy.{name}='{{\"{key}\": {json.dumps(a)}}}')."
                    )
        elif theirs != ours:
            raise ValueError(f"Backbone has {name}={theirs}, but this config has {ours}.")
    if config.stage2_normalization == "backbone":
        for name in DATA_WIDTH_FIELDS:
            theirs, ours = backbone_config.get(name), getattr(config, name)
            if theirs != ours:
                raise ValueError(
                    f"Backbone was trained with {name}={theirs}, but this dataset has {ours}; its statistics do not "
                    "apply: for another embodiment pass --policy.stage2_normalization=dataset (narrower data is "
                    "padded to the backbone's width)."
                )
    for name, what in INTERFACE_FIELDS.items():
        theirs = _normalize(backbone_config.get(name, _ABSENT_MEANS.get(name)))
        ours = _normalize(getattr(config, name))
        if theirs != ours:
            raise ValueError(
                f"Backbone was trained with {name}={theirs!r} ({what}), but this config has {ours!r}; "
                f"pass --policy.{name}={theirs} so Stage 2 matches its frozen backbone."
            )
    if backbone_config.get("type") != "decowam":
        return
    for name in FROZEN_PART_FIELDS:
        theirs, ours = backbone_config.get(name), getattr(config, name)
        if name == "vae_model_id" and backbone_config.get("vae_sha256") is not None:
            continue  # a pinned VAE may be a copy elsewhere: building it checks its weights against the hash
        if theirs != ours:
            raise ValueError(
                f"Backbone was trained with {name}={theirs!r}, but this config has {ours!r}; "
                f"pass --policy.{name}={theirs} so Stage 2 sees the backbone's latents and contexts."
            )


def _normalize(value):
    return list(value) if isinstance(value, (list, tuple)) else value


def read_backbone_weights(backbone_dir: Path) -> dict[str, torch.Tensor]:
    """All tensors of the backbone's `model.safetensors`, with a one-line error if unreadable."""
    weights = backbone_dir / WEIGHTS_FILE
    if not weights.exists():
        raise FileNotFoundError(f"Backbone {backbone_dir} has no {WEIGHTS_FILE}.")
    try:
        with safe_open(str(weights), framework="pt") as handle:
            return {key: handle.get_tensor(key) for key in handle.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise ValueError(f"Backbone weights {weights} are not a readable safetensors file ({exc}).") from exc


def load_backbone_into(model: torch.nn.Module, backbone_state: dict[str, torch.Tensor], prefix: str = "model.") -> None:
    """Copy the backbone tensors into `model` (a `DecowamWorldModel`), requiring every backbone tensor.

    Keys are the policy-level names (`model.mot.*`, `model.proprio_encoder.*`), the
    same in DECOWAM and LeRobot FastWAM checkpoints. The Stage-2 paths are not
    part of the backbone and keep their own initialisation.
    """
    expected = {k: v for k, v in model.state_dict().items() if not k.startswith("paths.")}
    state = {k.removeprefix(prefix): v for k, v in backbone_state.items() if k.startswith(prefix)}
    missing = sorted(set(expected) - set(state))
    if missing:
        raise ValueError(f"Backbone checkpoint lacks {len(missing)} backbone tensors, e.g. {missing[:3]}.")
    for key, tensor in expected.items():
        if tuple(state[key].shape) != tuple(tensor.shape):
            raise ValueError(
                f"Backbone tensor {key} has shape {tuple(state[key].shape)}, expected {tuple(tensor.shape)}."
            )
    with torch.no_grad():
        model.load_state_dict({k: state[k] for k in expected}, strict=False)
