"""Real-time chunking (LeRobot's RTC guidance) in both samplers, and the compiled action sampler."""

from __future__ import annotations

import pytest
import torch
from lerobot.policies.rtc.configuration_rtc import RTCConfig
from lerobot.policies.rtc.modeling_rtc import RTCProcessor
from lerobot.rollout.inference.rtc import _normalize_prev_actions_length, supports_rtc_inference

from lerobot_decowam.action_guidance import ChunkGuidance
from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, perturb_paths, tiny_config

HORIZON = 16  # RTC's execution horizon in these tests: the unexecuted actions it blends toward


def _policy(stage1_dir, **overrides) -> DecowamPolicy:
    torch.manual_seed(0)
    config = tiny_config(stage=2, backbone_path=str(stage1_dir), **overrides)
    return perturb_paths(DecowamPolicy(config))


def _prefix(width: int = 14, seed: int = 7) -> torch.Tensor:
    """What `lerobot-rollout`'s RTC engine passes: `[T, A]`, the previous chunk's unexecuted actions."""
    return torch.randn(HORIZON, width, generator=torch.Generator().manual_seed(seed))


def test_lerobot_rollout_accepts_decowam_for_rtc(stage1_dir):
    assert supports_rtc_inference(_policy(stage1_dir))


def test_a_guided_chunk_continues_the_actions_still_executing(stage1_dir):
    policy = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON))
    batch, prefix = live_batch(batch=1), _prefix()
    free = policy.predict_action_chunk(batch)[0]
    delay = 6
    guided = policy.predict_action_chunk(batch, inference_delay=delay, prev_chunk_left_over=prefix)[0]
    # The actions that run while the chunk is computed are the previous chunk's, to within a few hundredths
    # (the unguided chunk is more than one normalized unit away from them on average).
    assert (free[:delay] - prefix[:delay]).abs().mean() > 0.5
    assert (guided[:delay] - prefix[:delay]).abs().max() < 0.05
    # Past the delay the weight falls linearly to 0 at the horizon: the chunk blends from the old plan back
    # to its own, so it ends nearer its unguided self than it starts.
    start = (guided[:delay] - free[:delay]).abs().mean()
    end = (guided[HORIZON:] - free[HORIZON:]).abs().mean()
    assert end < 0.25 * start


def test_a_leftover_padded_to_the_horizon_by_lerobot_rollout_is_guided_as_the_leftover_itself(stage1_dir):
    policy = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON))
    batch, leftover = live_batch(batch=1), _prefix()[:10]
    # lerobot-rollout's RTC engine pads a short leftover with zero rows to the execution horizon.
    padded = _normalize_prev_actions_length(leftover, target_steps=HORIZON)
    assert padded.shape == (HORIZON, 14) and not padded[10:].any()
    own = policy.predict_action_chunk(batch, inference_delay=4, prev_chunk_left_over=leftover)
    torch.testing.assert_close(policy.predict_action_chunk(batch, inference_delay=4, prev_chunk_left_over=padded), own)
    # Rows that are actions, however near zero, are guided toward: the chunk's steps 10-15 would be pulled
    # toward the mean action if the padding were taken for actions.
    near_zero = torch.cat([leftover, torch.full((HORIZON - 10, 14), 1e-6)])
    toward = policy.predict_action_chunk(batch, inference_delay=4, prev_chunk_left_over=near_zero)
    assert (toward[0, 10:HORIZON] - own[0, 10:HORIZON]).abs().max() > 0.05
    assert (toward[0, 10:HORIZON].abs().mean()) < own[0, 10:HORIZON].abs().mean()


def test_the_first_chunk_and_a_policy_without_rtc_are_unguided(stage1_dir):
    with_rtc = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON))
    without = _policy(stage1_dir)
    batch = live_batch(batch=1)
    free = without.predict_action_chunk(batch)
    assert torch.equal(with_rtc.predict_action_chunk(batch, inference_delay=3, prev_chunk_left_over=None), free)
    assert torch.equal(without.predict_action_chunk(batch, inference_delay=3, prev_chunk_left_over=_prefix()), free)
    # `lerobot-rollout` sets `rtc_config` on a loaded policy and then calls `init_rtc_processor`.
    without.config.rtc_config = RTCConfig(execution_horizon=HORIZON)
    without.init_rtc_processor()
    assert not torch.equal(without.predict_action_chunk(batch, inference_delay=3, prev_chunk_left_over=_prefix()), free)


def test_cached_and_joint_samplers_are_guided_alike(stage1_dir):
    policy = _policy(stage1_dir)
    inputs = policy._deployment_inputs(live_batch())
    guidance = ChunkGuidance(RTCProcessor(RTCConfig(execution_horizon=HORIZON)), _prefix(), inference_delay=4)
    cached = policy.model.sample_actions(*inputs, guidance=guidance, **policy._sampling_kwargs())
    _, joint = policy.model.sample_joint(*inputs, num_video_frames=9, guidance=guidance, **policy._sampling_kwargs())
    torch.testing.assert_close(cached, joint, atol=1e-4, rtol=0)
    plain = policy.model.sample_actions(*inputs, **policy._sampling_kwargs())
    assert (cached - plain).abs().max() > 0.1


@pytest.mark.parametrize(
    ("prefix", "delay", "message"),
    [
        (
            torch.zeros(HORIZON, 20),
            2,
            r"does not fit a chunk of \(1, 48, 14\): expected at most 48 steps of at most 14",
        ),
        (torch.zeros(60, 14), 2, r"does not fit a chunk of \(1, 48, 14\)"),
        (torch.zeros(2, 2, HORIZON, 14), 2, r"must be \[T, A\] or \[B, T, A\], got \(2, 2, 16, 14\)"),
        (torch.zeros(HORIZON, 14), -1, r"must be a whole number of actions >= 0, got -1"),
    ],
)
def test_a_previous_chunk_that_does_not_fit_is_one_sentence(stage1_dir, prefix, delay, message):
    policy = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON))
    with pytest.raises(ValueError, match=message):
        policy.predict_action_chunk(live_batch(batch=1), inference_delay=delay, prev_chunk_left_over=prefix)


def test_unguided_channels_are_planned_afresh_while_the_others_continue_the_previous_chunk(stage1_dir):
    base = [7, 8, 9]
    every = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON))
    arm_only = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON), rtc_unguided_channels=base)
    batch, prefix, delay = live_batch(batch=1), _prefix(), 6
    free = every.predict_action_chunk(batch)[0]
    guided = every.predict_action_chunk(batch, inference_delay=delay, prev_chunk_left_over=prefix)[0]
    partly = arm_only.predict_action_chunk(batch, inference_delay=delay, prev_chunk_left_over=prefix)[0]
    arm = [c for c in range(14) if c not in base]
    assert (partly[:delay, arm] - prefix[:delay, arm]).abs().max() < 0.05  # as when every channel is guided
    assert (guided[:delay, base] - prefix[:delay, base]).abs().max() < 0.05
    # The base channels are left to the policy: as far from the previous chunk as the unguided chunk is.
    far = (free[:delay, base] - prefix[:delay, base]).abs().mean()
    assert far > 0.5 and (partly[:delay, base] - prefix[:delay, base]).abs().mean() > 0.5 * far


@pytest.mark.parametrize(
    ("channels", "message"),
    [([7, -1], r"`rtc_unguided_channels` \[7, -1\] must be distinct"), ([7, 7], r"must be distinct")],
)
def test_unguided_channels_that_are_no_channels_are_one_sentence(channels, message):
    with pytest.raises(DecowamConfigError, match=message):
        tiny_config(rtc_unguided_channels=channels)


def test_an_unguided_channel_past_the_chunk_is_one_sentence(stage1_dir):
    policy = _policy(stage1_dir, rtc_config=RTCConfig(execution_horizon=HORIZON), rtc_unguided_channels=[14])
    with pytest.raises(ValueError, match=r"\[14\] must be below the chunk's 14 action channels"):
        policy.predict_action_chunk(live_batch(batch=1), inference_delay=2, prev_chunk_left_over=_prefix())


def test_the_compiled_sampler_returns_the_same_actions(stage1_dir):
    eager = _policy(stage1_dir)
    # `aot_eager` traces and runs the captured graph without code generation: the same capture as the
    # default inductor backend at a fraction of the compile time (`benchmarks/compiled_sampler.py` times it).
    compiled = _policy(stage1_dir, compile_sampler=True, compile_backend="aot_eager")
    batch = live_batch()
    for seed in (1, 2):  # the second call reuses the compiled step
        batch = live_batch(seed=seed)
        torch.testing.assert_close(compiled.predict_action_chunk(batch), eager.predict_action_chunk(batch))


@pytest.mark.parametrize("prefix_max", [0, 4], ids=["guided", "given-actions"])
def test_a_compiled_sampler_deployed_with_rtc_compiles_before_the_robot_loop(stage1_dir, prefix_max):
    """LeRobot's RTC engine takes the largest chunk latency it has seen as every later chunk's delay,
    so no chunk inside the loop may include a compilation: `init_rtc_processor`, which `lerobot-rollout`
    calls before its loop, compiles both the first chunk's path and the continued one's."""
    torch._dynamo.reset()
    counters = torch._dynamo.utils.counters
    counters.clear()
    policy = _policy(stage1_dir, compile_sampler=True, compile_backend="aot_eager", executed_prefix_max=prefix_max)
    assert counters["stats"]["unique_graphs"] == 0  # nothing compiled before deployment is set up
    policy.config.rtc_config = RTCConfig(execution_horizon=HORIZON)
    policy.init_rtc_processor()
    compiled = counters["stats"]["unique_graphs"]
    # RTC's guidance reuses the first chunk's graph; given actions (a timestep per token) need their own.
    assert compiled >= (2 if prefix_max else 1)
    for _ in range(2):  # a first chunk, then continued chunks, as the engine calls them
        policy.predict_action_chunk(live_batch(batch=1))
        policy.predict_action_chunk(live_batch(batch=1), inference_delay=3, prev_chunk_left_over=_prefix())
    assert counters["stats"]["unique_graphs"] == compiled
    policy.init_rtc_processor()  # `lerobot-rollout` and the constructor both call it: compiled once
    assert counters["stats"]["unique_graphs"] == compiled
