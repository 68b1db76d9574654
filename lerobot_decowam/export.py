"""Export a Stage-2 checkpoint as one self-contained checkpoint (backbone weights included)."""

from __future__ import annotations

import shutil
from pathlib import Path

from .checkpoints import is_training_only
from .modeling_decowam import DecowamPolicy

PROCESSOR_GLOBS = ("policy_preprocessor*", "policy_postprocessor*")


def export_self_contained(checkpoint: str | Path, output: str | Path, deployment: bool = False) -> Path:
    """Write `checkpoint`'s policy with its backbone embedded to `output`; returns `output`.

    `deployment=True` leaves out the training-only teacher and prediction heads.
    The backbone reference (path, revision, sha256) stays in the config as provenance.
    """
    checkpoint, output = Path(checkpoint), Path(output)
    policy = DecowamPolicy.from_pretrained(checkpoint)
    if policy.config.stage != 2:
        raise ValueError(f"{checkpoint} is a Stage-{policy.config.stage} checkpoint; it is self-contained already.")
    policy.config.backbone_embedded = True
    state = {k: v for k, v in policy.state_dict().items() if not (deployment and is_training_only(k))}
    policy.save_pretrained(output, state_dict=state)
    for pattern in PROCESSOR_GLOBS:
        for path in checkpoint.glob(pattern):
            shutil.copy2(path, output / path.name)
    return output
