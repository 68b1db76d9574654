"""What a Stage-2 `lerobot-train` run must leave behind: trained paths on an untouched Stage-1 backbone.

A Stage-2 checkpoint re-reads its backbone from the Stage-1 file, so comparing a
reloaded policy with that file alone holds whatever training did. These checks
read what the run itself wrote: the path weights of two of its checkpoints and
the optimizer state LeRobot saves beside them.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch
from lerobot.configs import PreTrainedConfig
from safetensors.torch import load_file

from lerobot_decowam.hashing import file_sha256
from lerobot_decowam.modeling_decowam import DecowamPolicy

PATHS = ("adapters", "future", "base_arm", "ego")
PREFIX = "model.paths."


def _path_of(key: str) -> str:
    return key[len(PREFIX) :].split(".")[0]


def _fresh_paths(checkpoint: Path, seed: int) -> tuple[DecowamPolicy, dict[str, torch.Tensor]]:
    """A Stage-2 policy built anew from the checkpoint's config (same backbone), and its initial paths."""
    torch.manual_seed(seed)
    policy = DecowamPolicy(PreTrainedConfig.from_pretrained(checkpoint))
    return policy, {k: v.clone() for k, v in policy.state_dict().items() if k.startswith(PREFIX)}


def check_stage2_run(stage1: Path, output_dir: Path, stage1_sha256: str) -> DecowamPolicy:
    """Check a Stage-2 run in `output_dir` (two or more checkpoints) on the backbone `stage1`.

    `stage1_sha256` is the backbone file's hash taken before Stage 2 started. Returns the
    reloaded last checkpoint.
    """
    steps = sorted((output_dir / "checkpoints").glob("[0-9]*"))
    assert len(steps) >= 2, steps
    earlier, last = steps[0], steps[-1]
    checkpoint = last / "pretrained_model"
    trained = load_file(str(checkpoint / "model.safetensors"))
    fresh, init = _fresh_paths(checkpoint, seed=0)
    _, other_init = _fresh_paths(checkpoint, seed=1)

    # The checkpoint holds every path tensor of this configuration and nothing of the backbone.
    assert set(trained) == set(init)
    assert {_path_of(k) for k in trained} == set(PATHS)

    # Tensors whose initial value does not depend on the seed (the zero-initialised projections
    # that connect each path to the backbone, the adapters' alpha and LayerNorm): compare them
    # with the init itself. Each path has one, so an untrained or unconnected path shows here.
    seed_free = [k for k in init if torch.equal(init[k], other_init[k])]
    assert {_path_of(k) for k in seed_free} == set(PATHS), seed_free
    unchanged = [k for k in seed_free if torch.equal(trained[k], init[k])]
    assert not unchanged, f"Stage 2 left these path tensors at their initial values: {unchanged}"

    # Every path tensor, randomly initialised ones included, moved between the two checkpoints.
    before = load_file(str(earlier / "pretrained_model" / "model.safetensors"))
    frozen = [k for k in trained if torch.equal(before[k], trained[k])]
    assert not frozen, f"Path tensors not updated between {earlier.name} and {last.name}: {frozen}"

    # LeRobot's saved optimizer state: it optimized exactly the path parameters, each with a
    # non-zero gradient at every step, so no backbone tensor was ever updated.
    state = load_file(str(last / "training_state" / "optimizer_state.safetensors"))
    groups = json.loads((last / "training_state" / "optimizer_param_groups.json").read_text())
    indices = [i for group in groups for i in group["params"]]
    expected = [(name, p.shape) for name, p in fresh.named_parameters() if name.startswith(PREFIX)]
    assert len(indices) == len(expected), f"optimizer held {len(indices)} tensors, the paths have {len(expected)}"
    num_steps = json.loads((last / "training_state" / "training_step.json").read_text())["step"]
    for index, (name, shape) in zip(indices, expected, strict=True):
        assert state[f"state/{index}/exp_avg"].shape == shape, name
        assert state[f"state/{index}/step"].item() == num_steps, name
        assert state[f"state/{index}/exp_avg_sq"].any(), f"{name} never received a gradient"

    # The backbone file is the one Stage 2 started from, and the checkpoint is pinned to it.
    assert file_sha256(stage1 / "model.safetensors") == stage1_sha256
    config = json.loads((checkpoint / "config.json").read_text())
    assert config["backbone_path"] == str(stage1) and config["backbone_sha256"] == stage1_sha256

    # Reloaded: the Stage-1 backbone under the trained paths.
    policy = DecowamPolicy.from_pretrained(checkpoint)
    loaded = policy.state_dict()
    for key, value in load_file(str(stage1 / "model.safetensors")).items():
        assert torch.equal(loaded[key], value), key
    for key, value in trained.items():
        assert torch.equal(loaded[key], value), key
    return policy
