"""The learning-rate schedule: FastWAM's constant rate by default, a cosine decay when asked."""

from __future__ import annotations

import math

import pytest
import torch

from lerobot_decowam.configuration_decowam import DecowamConfigError

from .conftest import tiny_config


def learning_rates(config, training_steps: int) -> list[float]:
    optimizer = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))], lr=config.optimizer_lr)
    scheduler = config.get_scheduler_preset().build(optimizer, training_steps)
    rates = []
    for _ in range(training_steps + 1):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    return rates


def test_default_keeps_fastwam_constant_rate():
    assert tiny_config().get_scheduler_preset() is None


def test_cosine_decays_from_the_peak_to_the_floor_over_the_run():
    config = tiny_config(optimizer_lr=3e-4, scheduler_decay_steps=100, scheduler_decay_lr=3e-6)
    rates = learning_rates(config, 100)
    assert rates[0] == pytest.approx(3e-4)
    assert rates[50] == pytest.approx(3e-6 + (3e-4 - 3e-6) / 2)
    assert rates[100] == pytest.approx(3e-6)
    assert all(later <= earlier for earlier, later in zip(rates, rates[1:], strict=False))


def test_warmup_then_decay_and_a_shorter_run_scales_the_schedule():
    config = tiny_config(
        optimizer_lr=1e-3, scheduler_decay_steps=400, scheduler_warmup_steps=40, scheduler_decay_lr=0.0
    )
    rates = learning_rates(config, 200)  # half the schedule's length: warm-up to step 20, decay to step 200
    cosine = [1e-3 * 0.5 * (1 + math.cos(math.pi * step / 200)) for step in range(201)]
    assert all(rates[step] < rates[step + 1] for step in range(19))  # warming up
    assert rates[20:] == pytest.approx(cosine[20:])  # LeRobot's decay counts from step 0
    assert rates[200] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (dict(scheduler_decay_steps=100, scheduler_warmup_steps=100), "`scheduler_warmup_steps` \\(100\\) must"),
        (dict(scheduler_decay_steps=100, scheduler_decay_lr=1.0), "`scheduler_decay_lr` \\(1.0\\) must lie"),
    ],
)
def test_inconsistent_schedule_is_one_sentence(overrides, message):
    with pytest.raises(DecowamConfigError, match=message):
        tiny_config(**overrides)
