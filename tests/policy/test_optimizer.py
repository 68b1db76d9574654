"""DECOWAM's optimizer preset: AdamW's fused kernel, the same update as FastWAM's unfused AdamW."""

from __future__ import annotations

import draccus
import torch
from lerobot.optim.optimizers import AdamWConfig, OptimizerConfig

from lerobot_decowam.optimizer import FusedAdamWConfig

from .conftest import tiny_config


def trained_copy(config: AdamWConfig, steps: int = 25) -> list[torch.Tensor]:
    """Parameters of a small seeded model after `steps` steps of `config`'s optimizer on fixed gradients."""
    torch.manual_seed(0)
    model = torch.nn.Sequential(torch.nn.Linear(6, 5), torch.nn.GELU(), torch.nn.Linear(5, 3))
    optimizer = config.build(list(model.parameters()))
    inputs = torch.randn(32, 6, generator=torch.Generator().manual_seed(1))
    for _ in range(steps):
        loss = model(inputs).pow(2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return [p.detach().clone() for p in model.parameters()]


def test_preset_is_fused_adamw_with_fastwam_hyperparameters():
    config = tiny_config(optimizer_lr=2e-4)
    preset = config.get_optimizer_preset()
    assert isinstance(preset, FusedAdamWConfig)
    assert (preset.lr, preset.weight_decay) == (2e-4, config.optimizer_weight_decay)
    optimizer = preset.build([torch.nn.Parameter(torch.zeros(3))])
    assert optimizer.defaults["fused"] is True
    unfused = tiny_config(optimizer_fused=False).get_optimizer_preset()
    assert type(unfused) is AdamWConfig


def test_fused_kernel_computes_the_unfused_update():
    fused = trained_copy(FusedAdamWConfig(lr=1e-2, weight_decay=0.1))
    unfused = trained_copy(AdamWConfig(lr=1e-2, weight_decay=0.1))
    start = trained_copy(AdamWConfig(lr=1e-2), steps=0)
    for a, b, c in zip(fused, unfused, start, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
        assert not torch.equal(a, c)  # the parameters moved


def test_type_name_round_trips_as_a_resumed_run_reads_it():
    encoded = draccus.encode(FusedAdamWConfig(lr=3e-4), OptimizerConfig)  # as `train_config.json` holds it
    assert encoded["type"] == "adamw_fused"
    decoded = draccus.decode(OptimizerConfig, encoded)
    assert isinstance(decoded, FusedAdamWConfig) and decoded.lr == 3e-4
