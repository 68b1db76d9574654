"""Prefix copying: how much of its given actions a checkpoint trained for the delay carries into its plan."""

from __future__ import annotations

import pytest

from lerobot_decowam.evaluation.prefix_copying import channel_groups, prefix_copying
from lerobot_decowam.evaluation.replay import collate_items, load_policy, load_replay_dataset, replay_samples

from ..lerobot_cli import lerobot_train

DELAY = 3


@pytest.fixture(scope="module")
def measured_on(toy_dataset, tmp_path_factory):
    """A `tiny` checkpoint trained with `executed_prefix_max=4` through `lerobot-train`, and 4 of its items."""
    out = tmp_path_factory.mktemp("prefix_copying") / "train"
    checkpoint, _ = lerobot_train(toy_dataset, "local/toy", out, "--policy.executed_prefix_max=4", steps=2)
    policy, preprocessor, _ = load_policy(checkpoint, device="cpu")
    dataset = load_replay_dataset(toy_dataset, "local/toy", policy.config)
    items = [dataset[i] for i in replay_samples(dataset, [0, 1], 4, policy.config.action_horizon)]
    return policy, preprocessor, items


def test_given_actions_carry_their_whole_shift_and_planned_ones_are_the_models_own(measured_on):
    policy, preprocessor, items = measured_on
    measured = prefix_copying(policy, preprocessor, items, DELAY, shift=0.5, batch_size=2)
    assert set(measured.ratio) == {"arm", "base"} == set(channel_groups(policy.config))
    for ratio in measured.ratio.values():
        assert len(ratio) == policy.config.action_horizon
        assert ratio[:DELAY] == pytest.approx([1.0] * DELAY, abs=1e-4)  # returned as given
        assert max(abs(value - 1.0) for value in ratio[DELAY:]) > 0.01
    # The mean action's error is the recorded actions' own size over the executed window, in normalized units.
    batch = preprocessor(collate_items(items))
    window = slice(DELAY, DELAY + policy.config.n_action_steps)
    recorded, valid = batch["action"][:, window], (~batch["action_is_pad"][:, window]).float()
    expected = float(((recorded**2).mean(-1) * valid).sum() / valid.sum())
    assert measured.executed_mse["mean_action"] == pytest.approx(expected, rel=1e-5)
    assert measured.executed_mse["recorded"] != measured.executed_mse["none"] and measured.samples == 4


def test_a_checkpoint_not_trained_for_the_delay_or_a_longer_delay_is_one_sentence(measured_on):
    policy, preprocessor, items = measured_on
    with pytest.raises(ValueError, match=r"between 1 and the checkpoint's `executed_prefix_max` \(4\), got 5"):
        prefix_copying(policy, preprocessor, items, delay=5)
    with pytest.raises(ValueError, match="must be non-zero"):
        prefix_copying(policy, preprocessor, items, DELAY, shift=0.0)
    policy.config.executed_prefix_max = 0
    try:
        with pytest.raises(ValueError, match=r"trained to be given its delayed actions .* `executed_prefix_max=0`"):
            prefix_copying(policy, preprocessor, items, DELAY)
    finally:
        policy.config.executed_prefix_max = 4
