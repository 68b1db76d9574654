"""What of the state the backbone reads: `hidden_state_indices` and `state_dropout`."""

from __future__ import annotations

import copy

import pytest
import torch

from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, tiny_config, training_batch

BASE = [7, 8, 9]


def test_hidden_state_channels_leave_the_actions_unchanged_and_the_others_move_them():
    torch.manual_seed(0)
    policy = DecowamPolicy(tiny_config(hidden_state_indices=BASE))
    batch = live_batch()
    reference = policy.predict_action_chunk(batch)
    hidden = copy.deepcopy(batch)
    hidden["observation.state"][:, BASE] += 3.0
    torch.testing.assert_close(policy.predict_action_chunk(hidden), reference, atol=0, rtol=0)
    seen = copy.deepcopy(batch)
    seen["observation.state"][:, :7] += 3.0
    assert (policy.predict_action_chunk(seen) - reference).abs().max() > 1e-3


def test_state_dropout_hides_whole_states_of_that_fraction_of_samples_in_training_only():
    torch.manual_seed(0)
    model = DecowamPolicy(tiny_config(hidden_state_indices=BASE, state_dropout=0.3)).model
    state = torch.randn(4000, 9, 14) + 5.0  # no channel is 0 by chance
    original = state.clone()
    model.train()
    trained = model._backbone_state(state)
    dropped = (trained == 0).flatten(1).all(dim=1).float().mean().item()
    assert 0.27 < dropped < 0.33
    kept = ~(trained == 0).flatten(1).all(dim=1)
    assert torch.equal(trained[kept][..., BASE], torch.zeros_like(trained[kept][..., BASE]))
    assert torch.equal(trained[kept][..., :7], state[kept][..., :7])
    model.eval()
    deployed = model._backbone_state(state)
    assert torch.equal(deployed[..., BASE], torch.zeros_like(deployed[..., BASE]))
    assert torch.equal(deployed[..., :7], state[..., :7])
    assert torch.equal(state, original)  # the caller's state is not modified


def test_the_training_loss_does_not_read_hidden_state_channels():
    torch.manual_seed(0)
    policy = DecowamPolicy(tiny_config(hidden_state_indices=BASE))
    batch = training_batch()
    changed = copy.deepcopy(batch)
    changed["observation.state"][..., BASE] += 3.0
    torch.manual_seed(1)
    loss, _ = policy.forward(batch)
    torch.manual_seed(1)
    loss_changed, _ = policy.forward(changed)
    assert loss.item() == loss_changed.item()
    changed["observation.state"][..., :7] += 3.0
    torch.manual_seed(1)
    assert policy.forward(changed)[0].item() != loss.item()


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"hidden_state_indices": [7, 14]}, r"indices \[14\] outside the state's 0\.\.13"),
        ({"hidden_state_indices": [7, 7]}, r"\[7, 7\] repeats a channel"),
        ({"hidden_state_indices": list(range(14))}, r"hides the whole state; leave it out with `proprio_dim=0`"),
        ({"state_dropout": 1.0}, r"`state_dropout` must be in \[0, 1\), got 1\.0"),
        (
            {"state_dropout": 0.5, "proprio_dim": 0, "base_indices": [], "arm_indices": []},
            r"hide parts of `observation.state`, which this config leaves out",
        ),
    ],
)
def test_state_hiding_mistakes_are_one_sentence(fields, message):
    with pytest.raises(DecowamConfigError, match=message):
        tiny_config(**fields)
