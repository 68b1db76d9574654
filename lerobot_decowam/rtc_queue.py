"""LeRobot's RTC action queue, made to skip only the actions the robot executed.

`lerobot-rollout --inference.type=rtc` computes each chunk while the robot executes what is left of
the previous one. When the chunk arrives, LeRobot 0.6.1's `ActionQueue.merge` skips its first
`ceil(latency x fps)` actions, the time the computation took, whatever the robot did meanwhile.
The robot executes fewer when the queue held fewer: none for the first chunk of an episode, which
it waits for standing still, so it starts `ceil(latency x fps)` actions into its first plan (at
0.65 s and 15 Hz, 10 of a 24-action chunk). A DECOWAM chunk guided toward that plan then continues
the tail of an approach the robot never made instead of making it. Rounding the latency up also
skips one action more than the robot executed at most boundaries (LeRobot warns "Indexes diff is
not equal to real delay").

`skip_executed_actions_only()` makes the queue skip the actions the robot consumed while the chunk
was computed, which the queue already counts: none for a first chunk, and for a later chunk the
actions that ran meanwhile, so the new chunk joins where the robot is. It changes LeRobot's
`ActionQueue` for the whole process, once, and only when a DECOWAM policy is deployed with RTC
(`DecowamPolicy.init_rtc_processor`, with `config.rtc_skip_executed_only`, the default).
"""

from __future__ import annotations

import logging

from lerobot.policies.rtc.action_queue import ActionQueue

logger = logging.getLogger(__name__)

# The queue's rule for the actions a new chunk skips (LeRobot 0.6's private method; `None` in a release
# without it, where `skip_executed_actions_only` refuses rather than guess).
_LEROBOT_RESOLVE = getattr(ActionQueue, "_check_and_resolve_delays", None)


def _executed_while_computed(self: ActionQueue, real_delay: int, index_at_request: int | None = None) -> int:
    """The actions to skip from a new chunk: those the robot consumed since the chunk was asked for.

    Without the index at the request (LeRobot's own callers always pass it), LeRobot's rule stands.
    """
    if index_at_request is None:
        return _LEROBOT_RESOLVE(self, real_delay, index_at_request)
    return max(0, self.last_index - index_at_request)


def skip_executed_actions_only() -> None:
    """Make every `ActionQueue` of this process skip only executed actions from a new chunk (idempotent)."""
    if _LEROBOT_RESOLVE is None:
        raise RuntimeError(
            "This LeRobot's RTC ActionQueue has no `_check_and_resolve_delays`, which DECOWAM's rule for the "
            "actions a new chunk skips replaces (written for LeRobot 0.6); deploy with "
            "`--policy.rtc_skip_executed_only=false` to keep LeRobot's own rule."
        )
    if ActionQueue._check_and_resolve_delays is _executed_while_computed:
        return
    ActionQueue._check_and_resolve_delays = _executed_while_computed
    logger.info(
        "RTC: each new chunk skips the actions the robot executed while it was computed "
        "(LeRobot 0.6.1 skips ceil(latency x fps), also from a first chunk the robot waited for)."
    )


def lerobot_skips_by_latency() -> None:
    """Restore LeRobot's own rule (`ceil(latency x fps)` skipped from every chunk)."""
    if _LEROBOT_RESOLVE is not None:
        ActionQueue._check_and_resolve_delays = _LEROBOT_RESOLVE
