"""Training-time action conditioning: chunks trained and sampled with their first actions given."""

from __future__ import annotations

import logging

import pytest
import torch
from lerobot.policies.rtc.configuration_rtc import RTCConfig

from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.executed_prefix import ActionPrefix
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, perturb_paths, tiny_config, training_batch

HORIZON = 16


def _policy(stage1_dir, **overrides) -> DecowamPolicy:
    torch.manual_seed(0)
    config = tiny_config(stage=2, backbone_path=str(stage1_dir), **overrides)
    return perturb_paths(DecowamPolicy(config))


def _leftover(seed: int = 7) -> torch.Tensor:
    """What `lerobot-rollout`'s RTC engine passes: `[T, A]`, the previous chunk's unexecuted actions."""
    return torch.randn(HORIZON, 14, generator=torch.Generator().manual_seed(seed))


def test_the_delayed_actions_are_returned_as_executed_and_the_rest_is_planned(stage1_dir):
    policy = _policy(stage1_dir, executed_prefix_max=8, rtc_config=RTCConfig(execution_horizon=HORIZON))
    batch, leftover, delay = live_batch(batch=1), _leftover(), 5
    free = policy.predict_action_chunk(batch)[0]
    given = policy.predict_action_chunk(batch, inference_delay=delay, prev_chunk_left_over=leftover)[0]
    torch.testing.assert_close(given[:delay], leftover[:delay])  # exactly what the robot executes meanwhile
    # The rest is the model's own plan from the given actions: neither the leftover nor the free chunk.
    assert (given[delay:HORIZON] - leftover[delay:]).abs().mean() > 0.5
    assert (given[delay:] - free[delay:]).abs().max() > 1e-3


def test_cached_and_joint_samplers_take_the_given_actions_alike(stage1_dir):
    policy = _policy(stage1_dir, executed_prefix_max=8)
    inputs = policy._deployment_inputs(live_batch())
    prefix = ActionPrefix.executed(_leftover(), inference_delay=4, batch=3, limit=8)
    cached = policy.model.sample_actions(*inputs, prefix=prefix, **policy._sampling_kwargs())
    _, joint = policy.model.sample_joint(*inputs, num_video_frames=9, prefix=prefix, **policy._sampling_kwargs())
    torch.testing.assert_close(cached, joint, atol=1e-4, rtol=0)
    torch.testing.assert_close(cached[:, :4], _leftover()[:4].expand(3, 4, 14))
    plain = policy.model.sample_actions(*inputs, **policy._sampling_kwargs())
    assert (cached[:, 4:] - plain[:, 4:]).abs().max() > 1e-3


def test_a_delay_longer_than_trained_gives_only_the_trained_actions_and_says_so(stage1_dir, caplog):
    policy = _policy(stage1_dir, executed_prefix_max=3, rtc_config=RTCConfig(execution_horizon=HORIZON))
    leftover = _leftover()
    with caplog.at_level(logging.WARNING):
        given = policy.predict_action_chunk(live_batch(batch=1), inference_delay=6, prev_chunk_left_over=leftover)[0]
        policy.predict_action_chunk(live_batch(batch=1), inference_delay=6, prev_chunk_left_over=leftover)
    torch.testing.assert_close(given[:3], leftover[:3])
    assert (given[3:6] - leftover[3:6]).abs().mean() > 0.5
    warnings = [r for r in caplog.records if "exceeds the 3 this policy was trained" in r.getMessage()]
    assert len(warnings) == 1  # once per deployment, not per chunk


def test_a_per_token_timestep_equal_across_tokens_modulates_as_the_per_sample_one(stage1_dir):
    policy = _policy(stage1_dir)
    model = policy.model
    _, context, mask, cond = model._prepare(*policy._deployment_inputs(live_batch(batch=2)))
    actions = torch.randn(2, 48, model.action_expert.action_dim)
    timestep = torch.tensor([250.0, 700.0])
    plain = model._action_state(actions, timestep, context, mask, cond)
    per_token = model._action_state(actions, timestep.unsqueeze(1).expand(2, 48), context, mask, cond)
    assert per_token["t_mod"].shape == (2, 48, *plain["t_mod"].shape[1:])
    torch.testing.assert_close(per_token["t_mod"], plain["t_mod"].unsqueeze(1).expand_as(per_token["t_mod"]))


def test_training_gives_each_chunk_its_first_actions_clean_at_timestep_zero(stage1_dir):
    torch.manual_seed(0)
    policy = DecowamPolicy(tiny_config(executed_prefix_max=8))
    seen: list[torch.Tensor] = []
    policy.model.action_expert.action_encoder.register_forward_hook(lambda m, args, out: seen.append(args[0]))
    batch = training_batch(batch=6, seed=3)
    policy.train()
    loss, _ = policy.forward(batch)
    assert torch.isfinite(loss)
    tokens, clean = seen[0], _normalized_actions(policy, batch)
    counts = [int((tokens[b] - clean[b]).abs().amax(dim=-1).eq(0).cumprod(0).sum()) for b in range(6)]
    assert all(0 <= count <= 8 for count in counts) and max(counts) > 0, counts
    assert (tokens[:, 8:] - clean[:, 8:]).abs().mean() > 0.1  # the rest is noised as before


def _normalized_actions(policy: DecowamPolicy, batch: dict) -> torch.Tensor:
    """The training actions as the action expert reads them: `forward` takes the preprocessor's
    normalized batch, here the raw one, zero-padded to the backbone's width."""
    return policy.model._padded(batch["action"], policy.model.action_expert.action_dim)


def test_the_action_loss_is_on_the_actions_not_given():
    actions = torch.zeros(2, 6, 3)
    prefix = ActionPrefix(actions, torch.tensor([2, 0]))
    padding = prefix.loss_padding(torch.tensor([[False] * 5 + [True]] * 2), 6)
    assert padding.tolist() == [[True, True, False, False, False, True], [False] * 5 + [True]]
    assert prefix.timestep(torch.tensor([500.0, 300.0]), 6).tolist() == [[0, 0, 500, 500, 500, 500], [300] * 6]
    flow = prefix.hold(torch.ones(2, 6, 3))
    assert flow[0, :2].eq(0).all() and flow[0, 2:].eq(1).all() and flow[1].eq(1).all()


def test_training_samples_every_delay_up_to_its_maximum():
    generator = torch.Generator().manual_seed(0)
    known = ActionPrefix.sampled(torch.zeros(4000, 24, 2), 12, generator).known
    assert set(known.tolist()) == set(range(13))


def test_nothing_given_leaves_every_input_as_it_is():
    prefix = ActionPrefix.none(3, "cpu")
    actions, timestep = torch.randn(3, 8, 4), torch.tensor([1.0, 2.0, 3.0])
    assert prefix.start(actions) is actions and prefix.timestep(timestep, 8) is timestep
    assert prefix.hold(actions) is actions


@pytest.mark.parametrize(("value", "message"), [(48, r"in \[0, action_horizon=48\), got 48"), (-1, r"got -1")])
def test_a_prefix_maximum_that_leaves_nothing_to_plan_is_one_sentence(value, message):
    with pytest.raises(DecowamConfigError, match=message):
        tiny_config(executed_prefix_max=value)
