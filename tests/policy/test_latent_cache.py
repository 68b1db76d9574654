"""A latent cache trains exactly what encoding the video trains, and is refused where it does not apply."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from lerobot.datasets.factory import resolve_delta_timestamps
from lerobot.datasets.feature_utils import get_delta_indices
from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy, make_pre_post_processors

from lerobot_decowam.backbone.latent_cache import LatentCache, build_latent_cache, build_seconds, episode_clips
from lerobot_decowam.cameras import camera_video
from lerobot_decowam.evaluation.replay import collate_items
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import tiny_config
from .toy_dataset import make_toy_dataset

REPO_ID = "local/toy"


def _batch(dataset: LeRobotDataset, indices: list[int]) -> dict:
    return collate_items([dataset[i] for i in indices])


@pytest.fixture(scope="module")
def cache(toy_dataset, tmp_path_factory):
    """(a copy of the toy dataset, its metadata, a tiny Stage-1 policy for it, that policy's latent cache)."""
    root = tmp_path_factory.mktemp("cached") / "toy"
    shutil.copytree(toy_dataset, root)
    meta = LeRobotDatasetMetadata(REPO_ID, root=root)
    torch.manual_seed(0)
    policy = make_policy(tiny_config(), ds_meta=meta)
    return root, meta, policy, build_latent_cache(policy, root, REPO_ID, batch_size=16)


def test_cached_latents_give_the_loss_of_encoding_the_decoded_clip(cache):
    root, meta, policy, path = cache
    cached = make_policy(tiny_config(latent_cache=str(path)), ds_meta=meta)
    cached.load_state_dict(policy.state_dict())
    full = LeRobotDataset(REPO_ID, root=root, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    current = LeRobotDataset(REPO_ID, root=root, delta_timestamps=resolve_delta_timestamps(cached.config, meta))
    # With the cache, samples load only their current frame.
    assert current[0]["observation.images.head"].shape == (3, 64, 64)
    assert full[0]["observation.images.head"].shape == (9, 3, 64, 64)
    pre, _ = make_pre_post_processors(policy.config, dataset_stats=meta.stats)
    indices = [0, 31, 59, 100]  # 59 and 100 are near their episode's end: padded future frames
    losses = []
    for model, dataset in ((policy, full), (cached, current)):
        torch.manual_seed(3)
        loss, info = model.forward(pre(_batch(dataset, indices)))
        losses.append((loss.item(), info["loss_video"], info["loss_action"]))
    assert losses[0] == pytest.approx(losses[1], rel=1e-4)
    latents, padding = LatentCache(path, cached.config).lookup(torch.tensor(indices))
    assert latents.shape == (4, 48, 3, 4, 4) and padding.shape == (4, 9)
    with torch.no_grad():  # the rows are the latents of each index's own clip
        encoded = policy.model._encode_video_latents(camera_video(_batch(full, indices), policy.config))
    torch.testing.assert_close(latents, encoded.float(), rtol=1e-4, atol=1e-5)
    assert not padding[0].any() and padding[2, -1] and not padding[2, 0]


@pytest.mark.parametrize("stored", ["video", "image"])
def test_episode_clips_are_the_datasets_clips_each_frame_decoded_once(stored, tmp_path):
    root = make_toy_dataset(tmp_path / "toy", episodes=2, frames=20, camera=stored)
    meta = LeRobotDatasetMetadata(REPO_ID, root=root)
    config = tiny_config()
    config.set_dataset_feature_metadata(meta.features)
    deltas = resolve_delta_timestamps(config, meta)
    reference = LeRobotDataset(REPO_ID, root=root, delta_timestamps=deltas, video_backend="pyav")
    plain = LeRobotDataset(REPO_ID, root=root, video_backend="pyav")
    offsets = get_delta_indices(deltas, meta.fps)
    camera = "observation.images.head"
    seen = []
    for episode in (0, 1):  # episode 1 starts inside the shared video file
        for rows, batch in episode_clips(plain, [camera], offsets, episode, batch_size=6):
            assert len(rows) <= 6 and batch[camera].shape == (len(rows), 9, 3, 64, 64)
            for row, index in enumerate(rows.tolist()):
                item = reference[index]
                assert torch.equal(batch[camera][row], item[camera])
                assert torch.equal(batch[f"{camera}_is_pad"][row], item[f"{camera}_is_pad"])
            seen += rows.tolist()
    assert seen == list(range(40))
    assert batch[f"{camera}_is_pad"][-1, 1:].all()  # the last index's future frames lie past its episode


def test_checkpoints_do_not_carry_the_training_datasets_cache(cache, tmp_path):
    root, meta, _, path = cache
    cached = make_policy(tiny_config(latent_cache=str(path)), ds_meta=meta)
    cached.save_pretrained(tmp_path / "checkpoint")
    assert json.loads((tmp_path / "checkpoint" / "config.json").read_text())["latent_cache"] is None
    assert cached.config.latent_cache == str(path)
    assert DecowamPolicy.from_pretrained(tmp_path / "checkpoint").latent_cache is None


def test_a_cache_for_other_images_or_another_dataset_is_one_sentence(cache, tmp_path):
    root, meta, _, path = cache
    wider = tiny_config(image_size=(64, 128))
    wider.set_dataset_feature_metadata(meta.features)
    with pytest.raises(ValueError, match=r"built for image_size=\[64, 64\].*have \[64, 128\]; rebuild it"):
        LatentCache(path, wider)
    info = root / "meta" / "info.json"
    original = info.read_text()
    try:
        info.write_text(json.dumps({**json.loads(original), "robot_type": "another"}))
        config = tiny_config()
        config.set_dataset_feature_metadata(meta.features)
        with pytest.raises(ValueError, match="built for dataset="):
            LatentCache(path, config)
    finally:
        info.write_text(original)
    with pytest.raises(FileNotFoundError, match="build it with `decowam-cache-latents`"):
        LatentCache(tmp_path / "none.safetensors", config)


def test_a_matching_cache_is_reused_and_keeps_its_build_time(cache):
    root, _, policy, path = cache
    stamp = path.stat().st_mtime_ns
    assert build_seconds(path) is not None and build_seconds(path) >= 0
    assert build_latent_cache(policy, root, REPO_ID) == path
    assert path.stat().st_mtime_ns == stamp  # not encoded again
    assert build_latent_cache(policy, root, REPO_ID, batch_size=16, rebuild=True) == path
    assert path.stat().st_mtime_ns != stamp


def test_a_fitted_vae_keys_the_cache_by_its_weights_not_its_folder(cache, tmp_path):
    from lerobot_decowam.backbone.frozen_parts import build_tiny_vae
    from lerobot_decowam.backbone.latent_cache import cache_key

    root, meta, _, _ = cache
    vae = build_tiny_vae(torch.float32, "cpu").vae
    for folder in ("fitted", "copied"):
        vae.save_pretrained(tmp_path / folder / "vae")

    def key(folder: str) -> dict:
        config = tiny_config(vae_kind="pretrained", vae_model_id=str(tmp_path / folder))
        return cache_key(make_policy(config, ds_meta=meta).config, root)

    assert key("fitted") == key("copied")
    with torch.no_grad():
        next(vae.parameters()).add_(0.01)
    vae.save_pretrained(tmp_path / "copied" / "vae")  # refitted in place
    assert key("fitted")["vae"] != key("copied")["vae"]
