"""The frozen parts: seeded tiny builds, and the paper preset's loaders reading a local copy."""

from __future__ import annotations

import shutil

import pytest
import torch

from lerobot_decowam.backbone.frozen_parts import (
    ByteTokenizer,
    build_random_text_encoder,
    build_random_vae,
    build_text_encoder,
    build_tiny_text_encoder,
    build_tiny_vae,
    build_vae,
    vae_weights_sha256,
)


def test_tiny_parts_are_identical_on_every_build_and_leave_the_rng_alone():
    torch.manual_seed(123)
    expected_next = torch.rand(1)
    torch.manual_seed(123)
    first_vae, first_text = build_tiny_vae(torch.float32, "cpu"), build_tiny_text_encoder(torch.float32, "cpu")
    assert torch.equal(torch.rand(1), expected_next)
    second_vae, second_text = build_tiny_vae(torch.float32, "cpu"), build_tiny_text_encoder(torch.float32, "cpu")
    for a, b in ((first_vae, second_vae), (first_text, second_text)):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
            assert torch.equal(x, y), name


def test_tiny_vae_has_wan22_latent_shape_and_causal_first_frame():
    vae = build_tiny_vae(torch.float32, "cpu")
    video = torch.rand(1, 3, 9, 64, 64) * 2 - 1
    latents = vae.encode(video)
    assert latents.shape == (1, 48, 3, 4, 4)
    changed = video.clone()
    changed[:, :, 1:] = torch.rand_like(changed[:, :, 1:])
    torch.testing.assert_close(vae.encode(changed)[:, :, :1], latents[:, :, :1])
    torch.testing.assert_close(vae.encode(video[:, :, :1]), latents[:, :, :1], atol=1e-5, rtol=1e-5)


def test_random_parts_have_the_pretrained_shapes_without_a_download():
    """`random` builds Wan2.2-5B's VAE (counted on the meta device) and task contexts UMT5-XXL wide."""
    from lerobot_decowam.params import parameter_table

    with torch.device("meta"):
        vae = build_random_vae(torch.bfloat16, "meta")
    assert vae.z_dim == 48
    assert sum(p.numel() for p in vae.parameters()) / 1e6 == pytest.approx(parameter_table("paper")["vae_m"], abs=1e-6)
    text = build_random_text_encoder(4096, torch.float32, "cpu")
    ids, mask = ByteTokenizer(seq_len=16)(["pick up the box", "put it down"], return_mask=True)
    contexts = text(ids, mask)
    assert contexts.shape == (2, 16, 4096) and torch.isfinite(contexts).all()
    assert not torch.allclose(contexts[0], contexts[1])  # the task reaches the context
    again = build_text_encoder("random", "unused", torch.float32, "cpu", text_dim=4096)(ids, mask)
    torch.testing.assert_close(again, contexts)  # seeded, like the tiny parts


def test_byte_tokenizer_pads_truncates_and_masks():
    ids, mask = ByteTokenizer(seq_len=6)(["ab", "abcdefgh"], return_mask=True)
    assert ids.tolist() == [[ord("a") + 2, ord("b") + 2, 1, 0, 0, 0], [ord(c) + 2 for c in "abcdef"]]
    assert mask.tolist() == [[1, 1, 1, 0, 0, 0], [1] * 6]


def test_paper_loaders_read_a_local_copy_in_the_hub_layout(tmp_path):
    tiny_vae = build_tiny_vae(torch.float32, "cpu")
    tiny_vae.vae.save_pretrained(tmp_path / "vae")
    tiny_text = build_tiny_text_encoder(torch.float32, "cpu")
    tiny_text.model.save_pretrained(tmp_path / "text_encoder")
    vae = build_vae("pretrained", str(tmp_path), torch.float32, "cpu")
    text = build_text_encoder("pretrained", str(tmp_path), torch.float32, "cpu", text_dim=64)
    for loaded, original in ((vae, tiny_vae), (text, tiny_text)):
        for key, value in original.state_dict().items():
            assert torch.equal(loaded.state_dict()[key], value), key


def test_fitted_tiny_vae_reconstructs_better_and_loads_with_standardized_latents(toy_dataset, tmp_path):
    from lerobot_decowam.backbone.fit_vae import dataset_clips, fit_tiny_vae, save_fitted_vae

    clips = dataset_clips(toy_dataset, "local/toy", (64, 64), frames=5, stride=3)
    assert clips.shape[1:] == (3, 5, 64, 64) and clips.min() >= -1.0 and clips.max() <= 1.0
    vae, losses = fit_tiny_vae(clips, steps=6, batch_size=2, lr=3e-3)
    assert sum(losses[-2:]) < sum(losses[:2])
    save_fitted_vae(vae, clips, tmp_path)
    loaded = build_vae("pretrained", str(tmp_path), torch.float32, "cpu")
    with torch.no_grad():
        latents = loaded.encode(clips[:16])
    assert abs(latents.mean().item()) < 0.2 and 0.7 < latents.std().item() < 1.3


def test_vae_clips_come_from_the_chosen_episodes_with_frames_stride_apart(toy_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.fastwam.modeling_fastwam import _resize_frames

    from lerobot_decowam.backbone.fit_vae import dataset_clips

    dataset = LeRobotDataset("local/toy", root=toy_dataset)
    start = int(dataset.meta.episodes["dataset_from_index"][1])
    length = int(dataset.meta.episodes["dataset_to_index"][1]) - start
    clips = dataset_clips(toy_dataset, "local/toy", (64, 64), frames=5, stride=3, episodes=[1])
    assert len(clips) == sum(1 for first in range(0, length, 3) if first + 12 < length)
    cameras = sorted(key for key in dataset.meta.camera_keys)
    frame = torch.cat([_resize_frames(dataset[start + 3 + 6][key], (64, 64 // len(cameras))) for key in cameras], -1)
    assert torch.allclose(clips[1, :, 2], frame * 2.0 - 1.0)  # clip 1 starts 3 frames in; its frame 2 is 6 later
    everything = dataset_clips(toy_dataset, "local/toy", (64, 64), frames=5, stride=3)
    assert len(everything) > len(clips)


def test_a_pretrained_vae_is_pinned_by_its_hash_through_both_stages(tmp_path):
    from lerobot_decowam.modeling_decowam import DecowamPolicy

    from .conftest import tiny_config

    vae_dir = tmp_path / "vae_copy"
    build_tiny_vae(torch.float32, "cpu").vae.save_pretrained(vae_dir / "vae")
    frozen_vae = {"vae_kind": "pretrained", "vae_model_id": str(vae_dir)}
    stage1 = DecowamPolicy(tiny_config(**frozen_vae))
    assert stage1.config.vae_sha256 == vae_weights_sha256(str(vae_dir))
    stage1.save_pretrained(tmp_path / "stage1")
    stage2 = DecowamPolicy(tiny_config(stage=2, backbone_path=str(tmp_path / "stage1"), **frozen_vae))
    assert stage2.config.vae_sha256 == stage1.config.vae_sha256
    stage2.save_pretrained(tmp_path / "stage2")

    refitted = build_tiny_vae(torch.float32, "cpu").vae
    with torch.no_grad():
        next(refitted.parameters()).add_(0.01)
    refitted.save_pretrained(vae_dir / "vae")  # the same path, other weights
    with pytest.raises(ValueError, match="VAE .* has sha256 .* but this model was trained on"):
        DecowamPolicy.from_pretrained(tmp_path / "stage2")
    with pytest.raises(ValueError, match="VAE .* has sha256 .* but this model was trained on"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(tmp_path / "stage1"), **frozen_vae))
    shutil.rmtree(vae_dir)
    with pytest.raises(FileNotFoundError, match="is not a local folder and could not be fetched from the Hub"):
        DecowamPolicy.from_pretrained(tmp_path / "stage2")


def test_stage2_takes_a_copy_of_the_backbones_vae_and_refuses_other_weights(tmp_path):
    from lerobot_decowam.modeling_decowam import DecowamPolicy

    from .conftest import tiny_config

    vae = build_tiny_vae(torch.float32, "cpu").vae
    vae.save_pretrained(tmp_path / "fitted" / "vae")
    DecowamPolicy(tiny_config(vae_kind="pretrained", vae_model_id=str(tmp_path / "fitted"))).save_pretrained(
        tmp_path / "stage1"
    )
    shutil.copytree(tmp_path / "fitted", tmp_path / "copied")

    def stage2(folder: str) -> DecowamPolicy:
        vae_folder = {"vae_kind": "pretrained", "vae_model_id": str(tmp_path / folder)}
        return DecowamPolicy(tiny_config(stage=2, backbone_path=str(tmp_path / "stage1"), **vae_folder))

    assert stage2("copied").config.vae_sha256 == vae_weights_sha256(str(tmp_path / "fitted"))
    with torch.no_grad():
        next(vae.parameters()).add_(0.01)
    vae.save_pretrained(tmp_path / "refitted" / "vae")
    with pytest.raises(ValueError, match="VAE .* has sha256 .* but this model was trained on"):
        stage2("refitted")
