"""Bad configuration and bad input get one sentence naming the field and the expected value."""

from __future__ import annotations

import logging

import pytest
import torch

from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, tiny_config


def test_stage2_without_backbone_is_refused():
    with pytest.raises(DecowamConfigError, match="`stage=2` needs `backbone_path`"):
        tiny_config(stage=2)


def test_unknown_preset_and_stage():
    with pytest.raises(DecowamConfigError, match="`preset` must be one of"):
        tiny_config(preset="huge")
    with pytest.raises(DecowamConfigError, match="`stage` must be 1 or 2"):
        tiny_config(stage=3)


def test_base_indices_out_of_range_for_a_2d_embodiment():
    from lerobot.configs import FeatureType, PolicyFeature

    features = {
        "observation.image": PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64)),
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(2,)),
    }
    output = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))}
    kwargs = dict(action_dim=2, proprio_dim=2, input_features=features, output_features=output)
    with pytest.raises(DecowamConfigError, match=r"`base_indices` \[7, 8, 9\] has indices .* sets `base_indices=\[\]`"):
        tiny_config(arm_indices=[0, 1], base_indices=[7, 8, 9], **kwargs)
    # Left unset, the roles follow the 2-D action: both channels are the arm's, and there is no base.
    config = tiny_config(stage=2, backbone_embedded=True, **kwargs)
    assert (config.arm_indices, config.base_indices) == ([0, 1], [])
    assert config.active_paths() == {
        "adapters": True,
        "future_bottleneck": True,
        "base_arm": False,
        "ego_motion": False,
    }


def test_overlapping_channel_roles_are_refused():
    with pytest.raises(DecowamConfigError, match="share channels \\[7\\]"):
        tiny_config(arm_indices=[0, 1, 7])


def test_embodiment_without_base_turns_base_paths_off_and_says_so(stage1_dir, caplog):
    with caplog.at_level(logging.INFO, logger="lerobot_decowam"):
        policy = DecowamPolicy(
            tiny_config(stage=2, backbone_path=str(stage1_dir), base_indices=[], arm_indices=list(range(14)))
        )
    paths = policy.model.paths
    assert paths.base_arm is None and paths.ego is None
    assert paths.adapters is not None and paths.future is not None
    assert sum("base/arm factorization and ego-motion token are off" in r.message for r in caplog.records) == 1


def test_wrong_state_shape_names_the_field(stage1_dir):
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir)))
    obs = live_batch()
    obs["observation.state"] = torch.randn(3, 12)
    with pytest.raises(ValueError, match=r"`observation.state` must be \[B, 14\]"):
        policy.predict_action_chunk(obs)


def test_missing_state_and_task_are_named(stage1_dir):
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir)))
    obs = live_batch()
    with pytest.raises(ValueError, match="`observation.state` is required"):
        policy.predict_action_chunk({k: v for k, v in obs.items() if k != "observation.state"})
    with pytest.raises(KeyError, match="needs a `task` string"):
        policy.predict_action_chunk({k: v for k, v in obs.items() if k != "task"})


def test_action_noise_scale_out_of_range_is_refused():
    with pytest.raises(DecowamConfigError, match=r"`action_noise_scale` must be in \[0, 1\], got 1.5"):
        tiny_config(action_noise_scale=1.5)


def test_an_expert_config_overrides_only_the_keys_it_names():
    from lerobot_decowam.presets import get_preset

    # Finer video tokens on the same VAE latents: each latent cell its own token instead of 2x2 of them.
    config = tiny_config(video_dit_config={"patch_size": [1, 1, 1]})
    preset = get_preset("tiny", config.action_dim).video_dit
    assert config.video_dit_config == {**preset, "patch_size": [1, 1, 1], "action_dim": config.model_action_dim}
    assert config.action_dit_config == {**get_preset("tiny", config.action_dim).action_dit, "action_dim": 14}
    model = DecowamPolicy(config).model
    patch = [m for m in model.modules() if getattr(m, "patch_embedding", None) is not None]
    assert patch and all(tuple(m.patch_embedding.kernel_size) == (1, 1, 1) for m in patch)
    with pytest.raises(DecowamConfigError, match=r"^`action_dit_config` has no keys \[.patch_sizes.\]; the `tiny`"):
        tiny_config(action_dit_config={"patch_sizes": [1, 1, 1]})


def test_a_backbone_with_other_expert_sizes_names_the_key_and_the_flag(tmp_path):
    # A Stage-1 backbone with one video token per latent cell, and a Stage 2 left at the preset's patches.
    backbone = tmp_path / "pretrained_model"
    DecowamPolicy(tiny_config(video_dit_config={"patch_size": [1, 1, 1]})).save_pretrained(backbone)
    expected = (
        r"^Backbone has video_dit_config.patch_size=\[1, 1, 1\], but this config has \[1, 2, 2\]; use the backbone's "
        r"preset and sizes \(--policy.video_dit_config='\{\"patch_size\": \[1, 1, 1\]\}'\)\.$"
    )
    with pytest.raises(ValueError, match=expected):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(backbone)))
    # Given the key, Stage 2 builds on it.
    DecowamPolicy(tiny_config(stage=2, backbone_path=str(backbone), video_dit_config={"patch_size": [1, 1, 1]}))
