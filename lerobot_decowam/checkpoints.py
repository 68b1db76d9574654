"""Stage-2 checkpoint files: the trained paths only, checked against the configuration that loads them."""

from __future__ import annotations

from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save_file

from .backbone.reference import WEIGHTS_FILE

PATHS_PREFIX = "model.paths."
HUB_KWARGS = ("force_download", "resume_download", "proxies", "token", "cache_dir", "local_files_only", "revision")
CHECKPOINT_KIND_KEY = "decowam_checkpoint"
# Training-only parts of the paths: a deployment checkpoint may leave them out.
TRAINING_ONLY = (
    "model.paths.future.teacher.",
    "model.paths.future.student_head.",
    "model.paths.future.teacher_head.",
    "model.paths.base_arm.base_head.",
    "model.paths.base_arm.arm_head.",
    "model.paths.base_arm.cross_base_head.",
    "model.paths.base_arm.cross_arm_head.",
)


def is_training_only(key: str) -> bool:
    return key.startswith(TRAINING_ONLY)


def checkpoint_file(checkpoint: str | Path, name: str, hub_kwargs: dict) -> Path:
    """The file `name` of a checkpoint directory, or downloaded from the checkpoint's Hub repo."""
    local = Path(checkpoint) / name
    if Path(checkpoint).is_dir():
        if not local.exists():
            raise FileNotFoundError(f"Checkpoint {checkpoint} has no {name}, which its config names.")
        return local
    from huggingface_hub import hf_hub_download

    return Path(hf_hub_download(repo_id=str(checkpoint), filename=name, **hub_kwargs))


def save_paths_weights(state: dict[str, torch.Tensor], directory: str | Path) -> Path:
    """Write only the Stage-2 path tensors of a policy `state` dict to `<directory>/model.safetensors`."""
    paths = {k: v.detach().cpu().contiguous() for k, v in state.items() if k.startswith(PATHS_PREFIX)}
    path = Path(directory) / WEIGHTS_FILE
    save_file(paths, str(path), metadata={CHECKPOINT_KIND_KEY: "paths"})
    return path


def load_stage2_weights(policy: torch.nn.Module, model_file: str, paths_only: bool) -> None:
    """Load a Stage-2 checkpoint into `policy`: its paths (`paths_only`) or every tensor (self-contained).

    Training-only tensors may be absent (a deployment checkpoint); anything else
    missing, unexpected or of another shape is refused with the first offenders named.
    """
    try:
        with safe_open(model_file, framework="pt") as handle:
            stored = {key: handle.get_tensor(key) for key in handle.keys()}
    except Exception as exc:  # safetensors raises several types for a damaged file
        raise ValueError(f"Checkpoint weights {model_file} are not a readable safetensors file ({exc}).") from exc
    expected = {k: v for k, v in policy.state_dict().items() if k.startswith(PATHS_PREFIX) or not paths_only}
    missing = sorted(k for k in set(expected) - set(stored) if not is_training_only(k))
    unexpected = sorted(set(stored) - set(expected))
    if missing or unexpected:
        raise ValueError(
            f"Checkpoint {model_file} does not match this configuration's Stage-2 paths "
            f"(missing {missing[:3]}, unexpected {unexpected[:3]}); were other path switches used in training?"
        )
    for key, tensor in stored.items():
        if tuple(tensor.shape) != tuple(expected[key].shape):
            raise ValueError(
                f"Checkpoint tensor {key} has shape {tuple(tensor.shape)}, expected {tuple(expected[key].shape)}."
            )
    policy.load_state_dict(stored, strict=False)
