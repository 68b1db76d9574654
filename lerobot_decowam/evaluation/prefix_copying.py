"""How much of the actions it is given a policy trained for the delay carries into its plan.

A policy trained with `executed_prefix_max` is given, when deployed with RTC, the first `d`
actions of its previous chunk, those the robot executes while the new chunk is computed
(`executed_prefix.py`). It should continue them, but not take from them what its observation
contradicts: in training they were always the demonstration's own actions, a faithful cue for
anything the state hides (the base velocity, with `hidden_state_indices`), while at deployment they
are a plan made from an older observation. `prefix_copying` measures that on dataset samples: each
chunk is planned from its recorded first `d` actions, then again, on the same noise, with one group
of channels of those `d` actions shifted by `shift` (normalized units). The copy ratio at each
action of the chunk is the planned shift over the given one, averaged over the group's channels and
the samples: 1 carries the shift on entirely (as at the given actions themselves), 0 ignores it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch

from ..executed_prefix import ActionPrefix
from .replay import collate_items


@dataclass
class PrefixCopying:
    """`ratio[group][k]`: the copy ratio at action `k` of the chunk; `executed_mse[condition]`: the
    A-MSE against the recording over the actions executed after the delay (`d` to `d + n_action_steps`),
    planned with nothing given (`none`), with the recorded first `d` given (`recorded`), and of always
    predicting the dataset's mean action (`mean_action`, the scale)."""

    delay: int
    shift: float
    samples: int
    ratio: dict[str, list[float]]
    executed_mse: dict[str, float]

    def as_dict(self) -> dict:
        return asdict(self)


def channel_groups(config) -> dict[str, list[int]]:
    """The action channels shifted together: the arm (joints and gripper) and the base velocity."""
    groups = {"arm": list(config.arm_indices or []), "base": list(config.base_indices or [])}
    return {name: channels for name, channels in groups.items() if channels}


def _check(config, delay: int, shift: float) -> None:
    limit = getattr(config, "executed_prefix_max", 0)
    if not limit:
        raise ValueError(
            "Prefix copying measures a checkpoint trained to be given its delayed actions "
            "(`executed_prefix_max` > 0); this one has `executed_prefix_max=0`."
        )
    if not 0 < delay <= limit:
        raise ValueError(
            f"The delay must be between 1 and the checkpoint's `executed_prefix_max` ({limit}), got {delay}."
        )
    if shift == 0:
        raise ValueError("The shift of the given actions must be non-zero.")


def _plan(policy, inputs: tuple, given: torch.Tensor | None, delay: int) -> torch.Tensor:
    """The chunk `[B, K, A]` (normalized, on the host) planned from `inputs` with the first `delay`
    actions of `given [B, K, A]` given, or nothing given where `given` is None."""
    prefix = None
    if given is not None:
        prefix = ActionPrefix(given.to(policy.config.device), torch.full((given.shape[0],), delay, dtype=torch.long))
    return policy.model.sample_actions(*inputs, prefix=prefix, **policy._sampling_kwargs()).float().cpu()


@torch.no_grad()
def prefix_copying(
    policy, preprocessor, items: list[dict], delay: int, shift: float = 1.0, batch_size: int = 8
) -> PrefixCopying:
    """Copy ratios of `policy` (a `DecowamPolicy`) on dataset `items` (loaded with its delta timestamps),
    each of its `channel_groups` shifted by `shift` in turn over the first `delay` given actions."""
    config = policy.config
    _check(config, delay, shift)
    policy.eval()
    groups = channel_groups(config)
    executed = slice(delay, delay + config.n_action_steps)
    shifted = {name: torch.zeros(config.action_horizon) for name in groups}
    squared = {"none": 0.0, "recorded": 0.0, "mean_action": 0.0}
    counted, executed_count = torch.zeros(config.action_horizon), 0.0
    for first in range(0, len(items), batch_size):
        batch = preprocessor(collate_items(items[first : first + batch_size]))
        inputs = policy._deployment_inputs(batch)
        recorded = batch["action"][:, : config.action_horizon].float().cpu()
        valid = (~batch["action_is_pad"][:, : config.action_horizon]).float().cpu()
        from_recorded = _plan(policy, inputs, recorded, delay)
        # The mean action is zero in normalized units: its error is the recording's own size.
        planned = {"none": _plan(policy, inputs, None, delay), "recorded": from_recorded}
        for condition, chunk in {**planned, "mean_action": torch.zeros_like(recorded)}.items():
            error = (chunk - recorded)[:, executed] ** 2
            squared[condition] += float((error.mean(-1) * valid[:, executed]).sum())
        executed_count += float(valid[:, executed].sum())
        for name, channels in groups.items():
            given = recorded.clone()
            given[:, :delay, channels] += shift
            moved = (_plan(policy, inputs, given, delay) - from_recorded)[:, :, channels].mean(-1) / shift
            shifted[name] += (moved * valid).sum(0)
        counted += valid.sum(0)
    ratio = {name: (total / counted.clamp(min=1)).tolist() for name, total in shifted.items()}
    mse = {condition: total / max(executed_count, 1.0) for condition, total in squared.items()}
    return PrefixCopying(delay, shift, len(items), ratio, mse)
