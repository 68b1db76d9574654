"""Stage 2: frozen backbone, lean verifiable checkpoints, and clear errors for bad backbones."""

from __future__ import annotations

import json
import shutil

import pytest
import torch
from lerobot.policies.fastwam.modeling_fastwam import FastWAMPolicy
from safetensors.torch import load_file

from lerobot_decowam.backbone.fastwam_baseline import offline_fastwam_policy
from lerobot_decowam.checkpoints import is_training_only
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, perturb_paths, tiny_config, training_batch


def _backbone_state(policy) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in policy.state_dict().items() if not k.startswith("model.paths.")}


def test_stage2_trains_only_the_paths_and_leaves_the_backbone_bit_identical(stage1_dir, tmp_path):
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir)))
    start = load_file(str(stage1_dir / "model.safetensors"))
    trainable = {id(p) for p in policy.get_optim_params()}
    assert trainable == {id(p) for p in policy.model.paths.parameters()}
    optimizer = torch.optim.AdamW(policy.get_optim_params(), lr=1e-2, weight_decay=0.1)
    paths_before = {k: v.clone() for k, v in policy.model.paths.state_dict().items()}
    for step in range(3):
        loss, _ = policy.forward(training_batch(seed=step))
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    after = policy.state_dict()
    for key, tensor in start.items():
        assert torch.equal(after[key], tensor), key
    assert any(not torch.equal(v, policy.model.paths.state_dict()[k]) for k, v in paths_before.items())


def test_stage2_checkpoint_holds_only_paths_and_a_verified_backbone_reference(stage1_dir, tmp_path):
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir)))
    perturb_paths(policy)
    policy.save_pretrained(tmp_path / "s2")
    stored = load_file(str(tmp_path / "s2" / "model.safetensors"))
    assert stored and all(k.startswith("model.paths.") for k in stored)
    config = json.loads((tmp_path / "s2" / "config.json").read_text())
    assert config["backbone_path"] == str(stage1_dir) and len(config["backbone_sha256"]) == 64
    reloaded = DecowamPolicy.from_pretrained(tmp_path / "s2")
    for key, value in policy.state_dict().items():
        assert torch.equal(reloaded.state_dict()[key], value), key
    obs = live_batch()
    assert torch.equal(reloaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))


def test_backbone_hash_mismatch_is_refused(stage1_dir, tmp_path):
    backbone = tmp_path / "backbone"
    shutil.copytree(stage1_dir, backbone)
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(backbone)))
    policy.save_pretrained(tmp_path / "s2")
    weights = load_file(str(backbone / "model.safetensors"))
    key = next(iter(weights))
    weights[key] = weights[key] + 1.0
    from safetensors.torch import save_file

    save_file(weights, str(backbone / "model.safetensors"))
    with pytest.raises(ValueError, match="sha256 .* the backbone changed"):
        DecowamPolicy.from_pretrained(tmp_path / "s2")


def test_corrupt_and_incompatible_backbones_get_one_clear_error(stage1_dir, tmp_path):
    corrupt = tmp_path / "corrupt"
    shutil.copytree(stage1_dir, corrupt)
    (corrupt / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match="not a readable safetensors file"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(corrupt)))
    with pytest.raises(ValueError, match=r"video_dit_config.hidden_dim=128, but this config has 256"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), preset="small", image_size=(64, 64)))
    with pytest.raises(FileNotFoundError, match="neither a local checkpoint directory nor a Hub id"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(tmp_path / "missing" / "dir")))
    with pytest.raises(ValueError, match="trained with vae_kind='tiny', but this config has 'pretrained'"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), vae_kind="pretrained"))
    no_config = tmp_path / "no_config"
    shutil.copytree(stage1_dir, no_config)
    (no_config / "config.json").unlink()
    with pytest.raises(FileNotFoundError, match="has no config.json"):
        DecowamPolicy(tiny_config(stage=2, backbone_path=str(no_config)))


def test_a_lerobot_fastwam_checkpoint_is_a_valid_backbone(tmp_path):
    fastwam = offline_fastwam_policy(tiny_config())
    assert isinstance(fastwam, FastWAMPolicy)
    fastwam.save_pretrained(tmp_path / "fastwam")
    assert json.loads((tmp_path / "fastwam" / "config.json").read_text())["type"] == "fastwam"
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(tmp_path / "fastwam")))
    for key, value in fastwam.state_dict().items():
        assert torch.equal(policy.state_dict()[key], value), key
    obs = live_batch(batch=1)
    torch.testing.assert_close(policy.predict_action_chunk(obs), fastwam.predict_action_chunk(obs), atol=1e-5, rtol=0)


def test_deployment_load_needs_no_teacher_or_heads(stage1_dir, tmp_path):
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir)))
    perturb_paths(policy)
    policy.save_pretrained(tmp_path / "s2")
    weights = load_file(str(tmp_path / "s2" / "model.safetensors"))
    deployment = {k: v for k, v in weights.items() if not is_training_only(k)}
    assert len(deployment) < len(weights)
    from safetensors.torch import save_file

    save_file(deployment, str(tmp_path / "s2" / "model.safetensors"))
    reloaded = DecowamPolicy.from_pretrained(tmp_path / "s2")
    obs = live_batch()
    assert torch.equal(reloaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))


def test_checkpoint_from_other_path_switches_is_refused(stage1_dir, tmp_path):
    DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), use_ego_motion=False)).save_pretrained(
        tmp_path / "s2"
    )
    config = json.loads((tmp_path / "s2" / "config.json").read_text())
    config["use_ego_motion"] = True
    (tmp_path / "s2" / "config.json").write_text(json.dumps(config))
    with pytest.raises(ValueError, match="does not match this configuration's Stage-2 paths"):
        DecowamPolicy.from_pretrained(tmp_path / "s2")


def test_self_contained_export_loads_without_its_backbone(stage1_dir, tmp_path):
    from lerobot_decowam.cli.export import main as export_main

    backbone = tmp_path / "backbone"
    shutil.copytree(stage1_dir, backbone)
    policy = DecowamPolicy(tiny_config(stage=2, backbone_path=str(backbone)))
    perturb_paths(policy)
    policy.save_pretrained(tmp_path / "s2")
    assert export_main(["--checkpoint", str(tmp_path / "s2"), "--output", str(tmp_path / "full")]) == 0
    assert (
        export_main(["--checkpoint", str(tmp_path / "s2"), "--output", str(tmp_path / "deploy"), "--deployment"]) == 0
    )
    shutil.rmtree(backbone)
    obs = live_batch()
    expected = policy.predict_action_chunk(obs)
    for name in ("full", "deploy"):
        exported = DecowamPolicy.from_pretrained(tmp_path / name)
        assert exported.config.backbone_embedded
        assert torch.equal(exported.predict_action_chunk(obs), expected), name
    assert (tmp_path / "deploy" / "model.safetensors").stat().st_size < (
        tmp_path / "full" / "model.safetensors"
    ).stat().st_size


def test_a_hub_id_backbone_resolves_from_the_hub_cache_with_its_revision(stage1_dir, tmp_path):
    """A Hub id is resolved by `huggingface_hub` (here offline, from a cache laid out as the Hub's)."""
    import os
    import subprocess
    import sys

    commit = "0123456789abcdef0123456789abcdef01234567"
    repo = tmp_path / "hub" / "models--decowam-test--tiny-backbone"
    shutil.copytree(stage1_dir, repo / "snapshots" / commit)
    (repo / "refs").mkdir()
    (repo / "refs" / "main").write_text(commit)
    code = (
        "from lerobot_decowam.configuration_decowam import DecowamConfig\n"
        "from lerobot_decowam.modeling_decowam import DecowamPolicy\n"
        "config = DecowamConfig(preset='tiny', device='cpu', stage=2, backbone_path='decowam-test/tiny-backbone')\n"
        "p = DecowamPolicy(config)\n"
        "print(p.config.backbone_revision, p.config.backbone_sha256)\n"
    )
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HUB_CACHE": str(tmp_path / "hub")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    revision, digest = out.stdout.split()[-2:]
    assert revision == commit
    from lerobot_decowam.hashing import file_sha256

    assert digest == file_sha256(stage1_dir / "model.safetensors")
