"""Stage 2 sees what Stage 1 saw: its statistics, frames, prompt, horizon and causal attention."""

from __future__ import annotations

import logging
import shutil

import pytest
import torch
from lerobot.policies.factory import make_pre_post_processors

from lerobot_decowam.backbone.normalization import statistics_gap
from lerobot_decowam.configuration_decowam import DecowamConfig, DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, tiny_config


def _stats(mean: float, std: float) -> dict:
    value = {"mean": torch.full((14,), float(mean)), "std": torch.full((14,), float(std))}
    return {key: {k: v.clone() for k, v in value.items()} for key in ("observation.state", "action")}


@pytest.fixture
def backbone_with_stats(stage1_dir, tmp_path):
    """The Stage-1 checkpoint plus the preprocessor it was trained with (state/action mean 1, std 2)."""
    backbone = tmp_path / "backbone"
    shutil.copytree(stage1_dir, backbone)
    pre, _ = make_pre_post_processors(DecowamPolicy.config_class.from_pretrained(backbone), dataset_stats=_stats(1, 2))
    pre.save_pretrained(backbone)
    return backbone


def _normalized_state(config, dataset_stats) -> torch.Tensor:
    pre, _ = make_pre_post_processors(config, dataset_stats=dataset_stats)
    return pre({"observation.state": torch.full((14,), 5.0), "task": "x"})["observation.state"][0]


def test_stage2_normalizes_with_the_backbones_statistics_and_says_how_far_the_datasets_differ(
    backbone_with_stats, caplog
):
    config = tiny_config(stage=2, backbone_path=str(backbone_with_stats))
    with caplog.at_level(logging.INFO):
        state = _normalized_state(config, _stats(3, 2))
    torch.testing.assert_close(state, torch.full((14,), 2.0))  # (5 - 1) / 2: the backbone's, not (5 - 3) / 2
    assert "with the backbone's statistics" in caplog.text
    assert "mean shift up to 1.00 backbone std" in caplog.text


def test_stage2_can_normalize_with_the_new_datasets_statistics(backbone_with_stats, caplog):
    config = tiny_config(stage=2, backbone_path=str(backbone_with_stats), stage2_normalization="dataset")
    with caplog.at_level(logging.INFO):
        state = _normalized_state(config, _stats(3, 4))
    torch.testing.assert_close(state, torch.full((14,), 0.5))  # (5 - 3) / 4
    assert "with this dataset's statistics, not the backbone's" in caplog.text
    assert "std ratio up to 2.00" in caplog.text


def test_stage1_normalizes_with_the_dataset(stage1_dir):
    torch.testing.assert_close(_normalized_state(tiny_config(), _stats(3, 4)), torch.full((14,), 0.5))


def test_a_backbone_without_its_statistics_is_one_sentence(stage1_dir):
    config = tiny_config(stage=2, backbone_path=str(stage1_dir))
    with pytest.raises(FileNotFoundError, match="no policy_preprocessor.json.*stage2_normalization=dataset"):
        make_pre_post_processors(config, dataset_stats=_stats(0, 1))


def test_statistics_gap_ignores_constant_padding_channels():
    ours, theirs = _stats(0, 1), _stats(0, 1)
    for stats in (ours, theirs):
        stats["action"]["std"][10:] = 0.0
    ours["action"]["mean"][3] = 0.5
    ours["action"]["std"][4] = 4.0
    gap = statistics_gap(ours, theirs)["action"]
    assert gap == {"mean_shift_std": 0.5, "std_ratio": 4.0}


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ({"image_size": (64, 128)}, r"image_size=\[64, 64\] \(the camera frames it encodes\)"),
        ({"action_horizon": 24, "n_action_steps": 24}, r"action_horizon=48 \(the action chunk it predicts\)"),
        ({"prompt_template": "do: {task}"}, r"prompt_template='\{task\}' \(the instruction text"),
        ({"hidden_state_indices": [7, 8, 9]}, r"hidden_state_indices=\[\] \(the state channels it never read\)"),
        ({"encode_cameras_separately": True}, r"encode_cameras_separately=False \(whether it encodes each camera"),
        (
            {"num_video_frames": 25, "action_video_freq_ratio": 3, "action_horizon": 48},
            r"num_video_frames=49 \(the video window it predicts\)",
        ),
    ],
)
def test_backbone_interface_mismatch_is_one_sentence(stage1_dir, override, message):
    with pytest.raises(ValueError, match=message):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), **override))


def test_config_refuses_a_video_expert_that_is_not_first_frame_causal():
    video = DecowamConfig(preset="tiny").video_dit_config
    with pytest.raises(DecowamConfigError, match="first_frame_causal.*must not attend to future frames"):
        tiny_config(video_dit_config={**video, "video_attention_mask_mode": "bidirectional"})


def test_samplers_refuse_a_video_expert_that_is_not_first_frame_causal():
    policy = DecowamPolicy(tiny_config())
    policy.model.video_expert.video_attention_mask_mode = "bidirectional"
    with pytest.raises(ValueError, match="samplers need the video expert's `first_frame_causal`"):
        policy.predict_action_chunk(live_batch())
