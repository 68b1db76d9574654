"""Data narrower than its backbone (a 2-D embodiment on a 14-D FastWAM) is zero-padded inside the model."""

from __future__ import annotations

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, tiny_config, training_batch

WIDTH = 2  # PushT's two motors


def narrow_config(**overrides):
    """A tiny config for a 2-D action and state with one 64x64 camera (a PushT-like dataset)."""
    features = {
        "observation.images.image": PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64)),
        "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(WIDTH,)),
    }
    output = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(WIDTH,))}
    return tiny_config(
        **{
            "action_dim": WIDTH,
            "proprio_dim": WIDTH,
            "input_features": features,
            "output_features": output,
            **overrides,
        }
    )


def narrow_batch(seed: int = 0) -> dict:
    return training_batch(seed=seed, state_dim=WIDTH, action_dim=WIDTH)


def narrow_live() -> dict:
    return live_batch(state_dim=WIDTH)


def test_a_wider_backbone_trains_and_acts_at_the_datas_width():
    torch.manual_seed(0)
    policy = DecowamPolicy(narrow_config(max_action_dim=14, max_state_dim=14))
    assert policy.model.action_expert.action_dim == 14 and policy.model.proprio_dim == 14
    loss, metrics = policy.forward(narrow_batch())
    loss.backward()
    assert torch.isfinite(loss) and metrics["loss_action"] > 0
    chunk = policy.predict_action_chunk(narrow_live())
    assert chunk.shape == (3, 48, WIDTH) and torch.isfinite(chunk).all()


def test_the_action_loss_skips_the_padding_channels():
    model = DecowamPolicy(narrow_config(max_action_dim=14)).model
    g = torch.Generator().manual_seed(0)
    pred, target = torch.randn(2, 48, 14, generator=g), torch.randn(2, 48, 14, generator=g)
    timestep = torch.full((2,), 500.0)
    inputs = {"action_is_pad": torch.zeros(2, 48, dtype=torch.bool)}
    loss = model._compute_training_action_loss(inputs, pred, target, timestep)
    other_padding = pred.clone()
    other_padding[..., WIDTH:] += 10.0
    assert model._compute_training_action_loss(inputs, other_padding, target, timestep) == pytest.approx(loss.item())
    other_action = pred.clone()
    other_action[..., :WIDTH] += 1.0
    assert model._compute_training_action_loss(inputs, other_action, target, timestep) > loss


def test_the_sampler_holds_the_padding_on_its_noising_path_to_zero():
    model = DecowamPolicy(narrow_config(max_action_dim=14)).model
    noise = torch.randn(2, 48, 14, generator=torch.Generator().manual_seed(1))
    actions = noise
    timesteps, deltas = model._schedule(model.infer_action_scheduler, 10, None, actions.dtype)
    for timestep, delta in zip(timesteps, deltas, strict=True):
        sigma = model._sigma(model.infer_action_scheduler, timestep)
        # What training showed the backbone at this noise level: the padding's zeros noised, sigma * noise.
        assert actions[..., WIDTH:] == pytest.approx(sigma * noise[..., WIDTH:], abs=1e-5)
        flow = torch.randn_like(actions)  # whatever the model predicts
        actions = model.infer_action_scheduler.step(model._known_padding(flow, noise), delta, actions)
    assert actions[..., WIDTH:].abs().max() < 1e-5
    assert actions[..., :WIDTH].abs().max() > 0.1  # the real channels follow the model's flow


def test_stage2_on_a_narrower_embodiment_pads_to_its_backbone(stage1_dir, tmp_path):
    with pytest.raises(ValueError, match=r"action_dim=14, but this dataset has 2.*stage2_normalization=dataset"):
        DecowamPolicy(narrow_config(stage=2, backbone_path=str(stage1_dir)))
    torch.manual_seed(0)
    config = narrow_config(stage=2, backbone_path=str(stage1_dir), stage2_normalization="dataset")
    policy = DecowamPolicy(config)
    assert (config.max_action_dim, config.max_state_dim) == (14, 14)
    assert policy.model.action_expert.action_dim == 14 and policy.model.proprio_dim == 14
    assert policy.model.paths.future.action_shape == (48, WIDTH)  # the paths work at the data's width
    loss, _ = policy.forward(narrow_batch())
    loss.backward()
    assert torch.isfinite(loss)
    chunk = policy.predict_action_chunk(narrow_live())
    assert chunk.shape == (3, 48, WIDTH)
    policy.save_pretrained(tmp_path / "stage2")
    reloaded = DecowamPolicy.from_pretrained(tmp_path / "stage2")
    assert reloaded.config.max_action_dim == 14
    torch.testing.assert_close(reloaded.predict_action_chunk(narrow_live()), chunk)


def test_a_model_narrower_than_its_data_is_one_sentence(stage1_dir):
    with pytest.raises(DecowamConfigError, match=r"2-D action does not fit `max_action_dim`=1"):
        narrow_config(max_action_dim=1)
    with pytest.raises(DecowamConfigError, match=r"reads a 14-D state but this config gives it none"):
        DecowamPolicy(narrow_config(stage=2, backbone_path=str(stage1_dir), proprio_dim=0,
                                    stage2_normalization="dataset"))  # fmt: skip
    with pytest.raises(DecowamConfigError, match=r"`max_action_dim`=16, but the backbone's is 14"):
        DecowamPolicy(narrow_config(stage=2, backbone_path=str(stage1_dir), max_action_dim=16,
                                    stage2_normalization="dataset"))  # fmt: skip
