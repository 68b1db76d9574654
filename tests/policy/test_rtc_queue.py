"""Which actions LeRobot's RTC queue skips from a new chunk, under DECOWAM's rule and LeRobot's own."""

from __future__ import annotations

import pytest
import torch
from lerobot.policies.rtc.action_queue import ActionQueue
from lerobot.policies.rtc.configuration_rtc import RTCConfig

from lerobot_decowam import rtc_queue
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import tiny_config

CHUNK = 24


@pytest.fixture(autouse=True)
def _restore_lerobot_queue(monkeypatch):
    """Each test leaves LeRobot's `ActionQueue` as it found it."""
    monkeypatch.setattr(ActionQueue, "_check_and_resolve_delays", ActionQueue._check_and_resolve_delays)


def _chunk(start: int) -> torch.Tensor:
    """A `[24, 1]` chunk whose action `i` is `start + i`, so a queued action names its chunk and index."""
    return torch.arange(start, start + CHUNK, dtype=torch.float32).unsqueeze(1)


def _merge(queue: ActionQueue, chunk: torch.Tensor, latency_steps: int, executed_meanwhile: int) -> None:
    """What `lerobot-rollout`'s RTC thread does: note the index, compute (the robot runs on), merge."""
    before = queue.get_action_index()
    for _ in range(executed_meanwhile):
        queue.get()
    queue.merge(chunk, chunk, latency_steps, before)


def test_the_first_chunk_an_idle_robot_waited_for_starts_at_its_first_action():
    rtc_queue.skip_executed_actions_only()
    queue = ActionQueue(RTCConfig(enabled=True))
    _merge(queue, _chunk(0), latency_steps=10, executed_meanwhile=0)
    assert queue.qsize() == CHUNK and queue.get().item() == 0
    # LeRobot's own rule starts the same robot 10 actions into its plan.
    rtc_queue.lerobot_skips_by_latency()
    queue = ActionQueue(RTCConfig(enabled=True))
    _merge(queue, _chunk(0), latency_steps=10, executed_meanwhile=0)
    assert queue.qsize() == CHUNK - 10 and queue.get().item() == 10


def test_a_later_chunk_joins_after_the_actions_executed_while_it_was_computed():
    rtc_queue.skip_executed_actions_only()
    queue = ActionQueue(RTCConfig(enabled=True))
    _merge(queue, _chunk(0), latency_steps=10, executed_meanwhile=0)
    for _ in range(5):
        queue.get()
    # 9 actions ran while the next chunk took 9.75 control periods (LeRobot rounds that up to 10).
    _merge(queue, _chunk(100), latency_steps=10, executed_meanwhile=9)
    assert queue.get().item() == 109 and queue.qsize() == CHUNK - 10
    # A queue that ran dry during the computation: the robot executed the 3 actions it had, then waited.
    for _ in range(queue.qsize() - 3):
        queue.get()
    _merge(queue, _chunk(200), latency_steps=10, executed_meanwhile=5)
    assert queue.get().item() == 203


@pytest.mark.parametrize("skip_executed_only, first_action", [(True, 0), (False, 10)])
def test_a_decowam_policy_deployed_with_rtc_sets_the_rule_its_config_names(skip_executed_only, first_action):
    policy = DecowamPolicy(tiny_config(rtc_skip_executed_only=skip_executed_only))
    rtc_queue.lerobot_skips_by_latency() if skip_executed_only else rtc_queue.skip_executed_actions_only()
    policy.config.rtc_config = RTCConfig(execution_horizon=16)  # as `lerobot-rollout` sets it
    policy.init_rtc_processor()
    queue = ActionQueue(RTCConfig(enabled=True))
    _merge(queue, _chunk(0), latency_steps=10, executed_meanwhile=0)
    assert queue.get().item() == first_action


def test_a_policy_without_rtc_leaves_lerobot_queue_alone():
    rtc_queue.lerobot_skips_by_latency()
    lerobot_rule = ActionQueue._check_and_resolve_delays
    DecowamPolicy(tiny_config()).init_rtc_processor()
    assert ActionQueue._check_and_resolve_delays is lerobot_rule


def test_a_lerobot_whose_queue_has_no_such_rule_is_refused_in_one_sentence(monkeypatch):
    monkeypatch.setattr(rtc_queue, "_LEROBOT_RESOLVE", None)
    with pytest.raises(RuntimeError, match=r"no `_check_and_resolve_delays`.*rtc_skip_executed_only=false"):
        rtc_queue.skip_executed_actions_only()
