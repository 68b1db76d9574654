"""The scripted policy's processors: observations batched and on its device, actions back on the CPU; no
normalization, so the plan's actions reach the environment as written."""

from __future__ import annotations

from lerobot.processor import AddBatchDimensionProcessorStep, DeviceProcessorStep
from lerobot.processor.factory import make_policy_processor_pipelines

from lerobot_decowam.evaluation.scripted_policy.configuration_scripted import ScriptedConfig


def make_scripted_pre_post_processors(config: ScriptedConfig, dataset_stats=None):
    return make_policy_processor_pipelines(
        input_steps=[AddBatchDimensionProcessorStep(), DeviceProcessorStep(device=config.device)],
        output_steps=[DeviceProcessorStep(device="cpu")],
    )
