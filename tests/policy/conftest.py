from __future__ import annotations

from pathlib import Path

import pytest
import torch

from lerobot_decowam.configuration_decowam import DecowamConfig
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .toy_dataset import make_toy_dataset

BATCH = 3


def tiny_config(**overrides) -> DecowamConfig:
    return DecowamConfig(**{"preset": "tiny", "device": "cpu", **overrides})


def training_batch(batch: int = BATCH, seed: int = 0, state_dim: int = 14, action_dim: int = 14) -> dict:
    """A LeRobot-style training batch: 9 frames per camera, state with its deltas, 48 actions."""
    g = torch.Generator().manual_seed(seed)
    return {
        "observation.images.image": torch.rand(batch, 9, 3, 64, 64, generator=g),
        "observation.state": torch.randn(batch, 9, state_dim, generator=g),
        "action": torch.randn(batch, 48, action_dim, generator=g),
        "action_is_pad": torch.zeros(batch, 48, dtype=torch.bool),
        "task": ["pick up the box", "push the box", "pick up the box"][:batch] + ["walk"] * max(0, batch - 3),
    }


def live_batch(batch: int = BATCH, seed: int = 1, state_dim: int = 14) -> dict:
    """A deployment-style observation: the current frame, the current state, the instruction."""
    full = training_batch(batch, seed, state_dim=state_dim)
    return {
        "observation.images.image": full["observation.images.image"][:, 0].contiguous(),
        "observation.state": full["observation.state"][:, 0].contiguous(),
        "task": full["task"],
    }


def perturb_paths(policy: DecowamPolicy, scale: float = 0.05) -> DecowamPolicy:
    """Move every Stage-2 path parameter off its identity initialisation, as training would."""
    with torch.no_grad():
        for parameter in policy.model.paths.parameters():
            parameter.add_(scale * torch.randn_like(parameter))
    return policy


@pytest.fixture(scope="session")
def stage1_dir(tmp_path_factory) -> Path:
    """A saved Stage-1 tiny checkpoint with non-trivial (briefly trained) backbone weights."""
    torch.manual_seed(0)
    policy = DecowamPolicy(tiny_config())
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-3)
    for step in range(2):
        loss, _ = policy.forward(training_batch(seed=step))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    path = tmp_path_factory.mktemp("stage1") / "pretrained_model"
    policy.save_pretrained(path)
    return path


@pytest.fixture(scope="session")
def toy_dataset(tmp_path_factory) -> Path:
    return make_toy_dataset(tmp_path_factory.mktemp("data") / "toy", episodes=2, frames=60)
