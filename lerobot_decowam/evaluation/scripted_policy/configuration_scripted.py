"""`--policy.type=scripted`: a LeRobot policy that plays given actions, for checking simulator evaluations.

It is registered the way every LeRobot policy is (`PreTrainedConfig.register_subclass`), and
LeRobot's factory finds `ScriptedPolicy` in the sibling `modeling_scripted` module and
`make_scripted_pre_post_processors` in `processor_scripted`. `eval_scripted` imports this
module and then runs `lerobot-eval`'s own entry point; nothing else registers it.
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.configs import PreTrainedConfig
from lerobot.optim.optimizers import AdamConfig


@PreTrainedConfig.register_subclass("scripted")
@dataclass
class ScriptedConfig(PreTrainedConfig):
    """`plan`: a JSON file with one entry per evaluated episode, in order: a list of action rows, played one
    per step (the last one is held once they run out), or `"hold"`. Episodes past the list, and every
    episode without a plan, hold: they repeat the episode's first `observation.state` as the action."""

    plan: str | None = None
    push_to_hub: bool = False

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None

    def get_optimizer_preset(self) -> AdamConfig:
        return AdamConfig()

    def get_scheduler_preset(self) -> None:
        return None

    def validate_features(self) -> None:
        if "observation.state" not in (self.input_features or {}):
            raise ValueError("the scripted policy holds `observation.state`; the environment gives none.")
