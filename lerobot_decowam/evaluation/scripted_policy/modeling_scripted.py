"""The scripted policy: the actions of a plan, one per `select_action`, or the episode's first state held."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import OBS_STATE

from lerobot_decowam.evaluation.scripted_policy.configuration_scripted import ScriptedConfig


class ScriptedPolicy(PreTrainedPolicy):
    config_class = ScriptedConfig
    name = "scripted"

    def __init__(self, config: ScriptedConfig, **kwargs):
        super().__init__(config)
        self.plans = json.loads(Path(config.plan).read_text()) if config.plan else []
        # `lerobot-eval` resets the policy once at the start of every rollout: the first reset starts episode 0.
        self.episode = -1
        self.step = 0
        self.held: torch.Tensor | None = None

    def reset(self) -> None:
        self.episode += 1
        self.step = 0
        self.held: torch.Tensor | None = None

    def get_optim_params(self) -> dict:
        return {}

    def forward(self, batch: dict[str, torch.Tensor]):
        raise NotImplementedError("the scripted policy is not trained")

    def predict_action_chunk(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        return self.select_action(batch)[:, None]

    def select_action(self, batch: dict[str, torch.Tensor], **kwargs) -> torch.Tensor:
        state = batch[OBS_STATE]
        plan = self.plans[self.episode] if self.episode < len(self.plans) else "hold"
        if plan == "hold":
            if self.held is None:
                self.held = state.clone()
            action = self.held
        else:
            row = torch.tensor(plan[min(self.step, len(plan) - 1)], dtype=torch.float32, device=state.device)
            action = row.expand(state.shape[0], -1)
        self.step += 1
        return action
