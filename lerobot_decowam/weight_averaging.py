"""The mean of several checkpoints of one training run, written as a checkpoint of its own.

At a constant learning rate the weights keep moving around a minimum, and checkpoints of the same
run a few thousand steps apart act very differently in closed loop. Their average (stochastic weight
averaging, Izmailov et al. 2018) sits nearer the middle of that region. Any LeRobot checkpoint
works: the tensors of `model.safetensors` are averaged one at a time, every other file is the last
checkpoint's, so the result loads, deploys and serves as a Stage-2 backbone like the checkpoints
it comes from.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from pathlib import Path

import torch
from safetensors import safe_open
from safetensors.torch import save_file

WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
SOURCES_FILE = "averaged_from.json"
# Where a checkpoint's run was resumed or fine-tuned from: LeRobot writes it into the configuration
# of every checkpoint after a `--resume`, so it differs within one run and says nothing of the weights.
PROVENANCE_FIELDS = ("pretrained_path",)


class AveragingError(ValueError):
    """Checkpoints that cannot be averaged; the message names the checkpoint and what differs."""


def _open_weights(checkpoint: Path):
    weights = checkpoint / WEIGHTS_FILE
    if not weights.is_file():
        raise AveragingError(f"Checkpoint {checkpoint} has no {WEIGHTS_FILE}; expected a pretrained_model directory.")
    try:
        return safe_open(str(weights), framework="pt")
    except Exception as error:  # safetensors raises its own error types for a truncated or foreign file
        raise AveragingError(f"{weights} is not a readable safetensors file ({error}).") from None


def _config(checkpoint: Path) -> dict:
    """The checkpoint's configuration without its provenance fields."""
    path = checkpoint / CONFIG_FILE
    if not path.is_file():
        raise AveragingError(f"Checkpoint {checkpoint} has no {CONFIG_FILE}; expected a pretrained_model directory.")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise AveragingError(f"{path} is not valid JSON ({error}).") from None
    return {key: value for key, value in config.items() if key not in PROVENANCE_FIELDS}


def _first_differences(first: set[str], other: set[str], count: int = 3) -> str:
    missing, extra = sorted(first - other)[:count], sorted(other - first)[:count]
    return ", ".join([*(f"missing {key}" for key in missing), *(f"extra {key}" for key in extra)])


def average_checkpoints(checkpoints: Sequence[str | Path], output: str | Path) -> Path:
    """Write to `output` the last of `checkpoints` with every floating-point tensor replaced by the mean
    over all of them; returns `output`.

    The checkpoints must come from one configuration (`config.json` equal but for where a resumed
    run came from) and hold the same tensors with the same shapes and dtypes; non-float tensors
    must be equal and are kept. Each mean
    is taken in float64 and stored in the tensor's own dtype. `output` must not exist yet, so no
    checkpoint is overwritten; `averaged_from.json` in it lists the sources.
    """
    sources = [Path(c) for c in checkpoints]
    output = Path(output)
    if len(sources) < 2:
        raise AveragingError(f"Averaging needs at least two checkpoints, got {len(sources)}.")
    if output.exists():
        raise AveragingError(f"Output {output} already exists; choose a new directory.")
    configs = [_config(c) for c in sources]
    for source, config in zip(sources[1:], configs[1:], strict=True):
        if config != configs[0]:
            changed = sorted(k for k in config.keys() | configs[0].keys() if config.get(k) != configs[0].get(k))
            raise AveragingError(
                f"Checkpoint {source} has another configuration than {sources[0]} (differs in {', '.join(changed[:5])})"
                "; only checkpoints of one run can be averaged."
            )
    handles = [_open_weights(c) for c in sources]
    keys = set(handles[0].keys())
    metadata = handles[0].metadata()
    for source, handle in zip(sources[1:], handles[1:], strict=True):
        if set(handle.keys()) != keys:
            differences = _first_differences(keys, set(handle.keys()))
            raise AveragingError(f"Checkpoint {source} holds other tensors than {sources[0]} ({differences}).")
        if handle.metadata() != metadata:
            raise AveragingError(f"Checkpoint {source} has other safetensors metadata than {sources[0]}.")
    averaged: dict[str, torch.Tensor] = {}
    for key in sorted(keys):
        # One tensor of one checkpoint at a time beside the running sum: a 5B backbone fits.
        first = handles[0].get_tensor(key)
        total = first.to(torch.float64) if first.is_floating_point() else None
        for source, handle in zip(sources[1:], handles[1:], strict=True):
            tensor = handle.get_tensor(key)
            if tensor.shape != first.shape or tensor.dtype != first.dtype:
                raise AveragingError(
                    f"Tensor {key} is {tuple(tensor.shape)} {tensor.dtype} in {source} and "
                    f"{tuple(first.shape)} {first.dtype} in {sources[0]}."
                )
            if total is not None:
                total += tensor.to(torch.float64)
            elif not torch.equal(tensor, first):
                raise AveragingError(f"Non-float tensor {key} differs between {sources[0]} and {source}.")
        averaged[key] = first if total is None else (total / len(sources)).to(first.dtype)
    shutil.copytree(sources[-1], output, ignore=shutil.ignore_patterns(WEIGHTS_FILE, SOURCES_FILE))
    save_file(averaged, str(output / WEIGHTS_FILE), metadata=metadata)
    (output / SOURCES_FILE).write_text(json.dumps({"mean_of": [str(c) for c in sources]}, indent=1))
    return output


def last_checkpoints(run: str | Path, count: int) -> list[Path]:
    """The `pretrained_model` directories of the last `count` numbered checkpoints of a `lerobot-train`
    output directory, oldest first."""
    folder = Path(run) / "checkpoints"
    saved = sorted((p for p in folder.glob("[0-9]*") if (p / "pretrained_model").is_dir()), key=lambda p: int(p.name))
    if len(saved) < count:
        raise AveragingError(f"{folder} holds {len(saved)} numbered checkpoints; {count} were asked for.")
    return [p / "pretrained_model" for p in saved[-count:]]
