"""`encode_cameras_separately`: each camera's latents depend on its own frames only."""

from __future__ import annotations

import pytest
import torch

from lerobot_decowam.backbone.latent_cache import KEY_DEFAULTS, cache_key
from lerobot_decowam.configuration_decowam import DecowamConfigError
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import tiny_config

FEATURES = {
    "observation.images.head": {"dtype": "video"},
    "observation.images.wrist": {"dtype": "video"},
    "observation.state": {"dtype": "float32", "shape": (14,)},
    "action": {"dtype": "float32", "shape": (14,)},
}


def two_camera_config(**overrides):
    config = tiny_config(**{"image_size": (64, 128), **overrides})
    config.set_dataset_feature_metadata(FEATURES)
    return config


def head_latents_when_the_wrist_changes(policy: DecowamPolicy) -> tuple[torch.Tensor, torch.Tensor]:
    """The head camera's latent columns (the left half) of two frames that differ in the wrist half only."""
    torch.manual_seed(0)
    video = torch.rand(1, 3, 1, 64, 128)
    changed = video.clone()
    changed[..., 64:] = torch.rand(1, 3, 1, 64, 64)
    with torch.no_grad():
        latents = [policy.model._encode_video_latents(v) for v in (video, changed)]
    half = latents[0].shape[-1] // 2
    return latents[0][..., :half], latents[1][..., :half]


def test_separately_encoded_cameras_do_not_reach_into_each_others_latents():
    apart = DecowamPolicy(two_camera_config(encode_cameras_separately=True))
    assert apart.model.camera_views == 2
    head, head_changed = head_latents_when_the_wrist_changes(apart)
    assert torch.equal(head, head_changed)
    # The same VAE encoding the side-by-side frame mixes the wrist into the head's columns.
    joint = DecowamPolicy(two_camera_config())
    joint.model.vae.load_state_dict(apart.model.vae.state_dict())
    head, head_changed = head_latents_when_the_wrist_changes(joint)
    assert (head - head_changed).abs().max() > 1e-4


def test_separate_latents_are_each_cameras_own_encoding_side_by_side():
    policy = DecowamPolicy(two_camera_config(encode_cameras_separately=True))
    video = torch.rand(2, 3, 5, 64, 128)
    with torch.no_grad():
        latents = policy.model._encode_video_latents(video)
        policy.model.camera_views = 1
        head = policy.model._encode_video_latents(video[..., :64].contiguous())
        wrist = policy.model._encode_video_latents(video[..., 64:].contiguous())
    torch.testing.assert_close(latents, torch.cat([head, wrist], dim=-1))


def test_a_camera_width_the_vae_cannot_encode_alone_is_one_sentence():
    with pytest.raises(DecowamConfigError, match=r"each of the 2 cameras at 40 pixels wide.*multiple of 16"):
        two_camera_config(image_size=(64, 80), encode_cameras_separately=True)
    two_camera_config(image_size=(64, 80))  # the joint frame (80 wide) is encoded whole


def test_caches_tell_the_two_encodings_apart(tmp_path):
    (tmp_path / "meta").mkdir()
    (tmp_path / "meta" / "info.json").write_text("{}")
    joint, apart = two_camera_config(), two_camera_config(encode_cameras_separately=True)
    assert "camera_views" not in cache_key(joint, tmp_path)  # the keys of caches built before the option
    assert cache_key(apart, tmp_path)["camera_views"] == 2 != KEY_DEFAULTS["camera_views"]


def test_imagined_frames_decode_each_camera_from_its_own_latents():
    policy = DecowamPolicy(two_camera_config(encode_cameras_separately=True))
    with torch.no_grad():
        latents = policy.model._encode_video_latents(torch.rand(1, 3, 5, 64, 128))
        changed = latents.clone()
        changed[..., latents.shape[-1] // 2 :] += 1.0  # the wrist's latents only
        frames, frames_changed = policy.model._decode_video(latents), policy.model._decode_video(changed)
    assert frames.shape[-2:] == (64, 128)
    assert torch.equal(frames[..., :64], frames_changed[..., :64])
    assert not torch.equal(frames[..., 64:], frames_changed[..., 64:])
