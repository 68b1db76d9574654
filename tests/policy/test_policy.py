"""DECOWAM as a LeRobot policy: the checks of LeRobot's own policy tests plus DECOWAM's contracts."""

from __future__ import annotations

import copy
import dataclasses
import json
import shutil
import subprocess
import sys

import pytest
import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

import lerobot_policy_decowam  # noqa: F401  (the module LeRobot's plugin discovery imports)
from lerobot_decowam.configuration_decowam import DecowamConfig
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import BATCH, live_batch, perturb_paths, tiny_config, training_batch


def _stage2(stage1_dir, **overrides) -> DecowamPolicy:
    return DecowamPolicy(tiny_config(stage=2, backbone_path=str(stage1_dir), **overrides))


def test_registered_name_resolves_policy_and_processors():
    assert "decowam" in PreTrainedConfig.get_known_choices()
    assert get_policy_class("decowam") is DecowamPolicy
    config = tiny_config()
    assert config.type == "decowam"
    pre, post = make_pre_post_processors(config, dataset_stats=None)
    assert pre is not None and post is not None


# Run in a fresh interpreter from an empty folder: only the installed distribution can register the plugin.
DISCOVERY = """
import json, sys
from lerobot.configs import PreTrainedConfig
from lerobot.envs.configs import EnvConfig
from lerobot.utils.import_utils import register_third_party_plugins

def ours():
    return sorted(m for m in sys.modules if m.split(".")[0] in ("lerobot_decowam", "lerobot_policy_decowam"))

before = {"modules": ours(), "policy": "decowam" in PreTrainedConfig.get_known_choices()}
register_third_party_plugins()
from lerobot.policies.factory import get_policy_class, make_pre_post_processors

config = PreTrainedConfig.get_choice_class("decowam")(preset="tiny", device="cpu")
policy = get_policy_class("decowam")
pre, post = make_pre_post_processors(config, dataset_stats=None)
print(json.dumps({
    "before": before,
    "imported": "lerobot_policy_decowam" in sys.modules,
    "policy": "decowam" in PreTrainedConfig.get_known_choices(),
    "env": "armdog_sim" in EnvConfig.get_known_choices(),
    "classes": [type(config).__module__, policy.__module__ + "." + policy.__name__],
    "processors": pre is not None and post is not None,
}))
"""


def test_plugin_discovery_registers_decowam_in_a_fresh_interpreter(tmp_path):
    from importlib.metadata import distribution

    assert distribution("lerobot_policy_decowam").metadata["Name"] == "lerobot_policy_decowam"
    out = subprocess.run([sys.executable, "-c", DISCOVERY], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    # Importing LeRobot alone knows nothing of DECOWAM; discovery alone brings it in.
    assert result["before"] == {"modules": [], "policy": False}
    assert result["imported"] and result["policy"] and result["env"] and result["processors"]
    assert result["classes"] == [
        "lerobot_decowam.configuration_decowam",
        "lerobot_decowam.modeling_decowam.DecowamPolicy",
    ]


def test_config_round_trip(tmp_path):
    config = tiny_config(use_ego_motion=False, base_indices=[7, 8, 9], lambda_q=0.3)
    config._save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    assert isinstance(loaded, DecowamConfig)
    for field in dataclasses.fields(DecowamConfig):
        assert getattr(loaded, field.name) == getattr(config, field.name), field.name


def test_a_config_without_the_state_keeps_it_out_after_saving_and_a_new_dataset(tmp_path):
    config = tiny_config(proprio_dim=0, base_indices=[], arm_indices=[])
    assert config.proprio_dim is None and not config.use_state
    config._save_pretrained(tmp_path)
    loaded = PreTrainedConfig.from_pretrained(tmp_path)
    # A resumed run declares its dataset again, state included: the state must stay out.
    features = {
        "observation.images.image": {"dtype": "video", "shape": [64, 64, 3], "names": None},
        "observation.state": {"dtype": "float32", "shape": [14], "names": None},
        "action": {"dtype": "float32", "shape": [14], "names": None},
    }
    loaded.set_dataset_feature_metadata(features)
    assert loaded.proprio_dim is None and "observation.state" not in loaded.input_features
    assert DecowamPolicy(loaded).model.proprio_encoder is None
    with_state = tiny_config()
    with_state.set_dataset_feature_metadata(features)
    assert with_state.proprio_dim == 14 and "observation.state" in with_state.input_features


def test_presets_fill_only_unset_fields():
    config = DecowamConfig(preset="tiny", image_size=(96, 128), device="cpu")
    assert config.image_size == (96, 128)
    assert config.video_dit_config["hidden_dim"] == 128
    paper = DecowamConfig(preset="paper", device="cpu", stage=2, backbone_embedded=True)
    assert paper.image_size == (320, 384) and paper.video_dit_config["hidden_dim"] == 3072
    assert (paper.action_horizon, paper.model_video_frames, paper.action_dim) == (48, 9, 14)


def test_forward_does_not_mutate_the_batch(stage1_dir):
    policy = _stage2(stage1_dir)
    batch = training_batch()
    before = copy.deepcopy(batch)
    loss, metrics = policy.forward(batch)
    assert torch.isfinite(loss)
    for key in ("loss_video", "loss_action", "loss_q", "loss_disent"):
        assert key in metrics
    assert batch.keys() == before.keys()
    for key, value in before.items():
        if isinstance(value, torch.Tensor):
            assert torch.equal(batch[key], value), key
        else:
            assert batch[key] == value


def test_select_action_shapes_and_queue(stage1_dir):
    policy = _stage2(stage1_dir, n_action_steps=5)
    policy.reset()
    obs = live_batch()
    first = policy.select_action(obs)
    assert first.shape == (BATCH, 14)
    assert len(policy._action_queue) == 4
    for _ in range(4):
        policy.select_action(obs)
    assert len(policy._action_queue) == 0
    assert policy.predict_action_chunk(obs).shape == (BATCH, 48, 14)


def test_predict_video_returns_eight_future_frames_in_unit_range(stage1_dir):
    frames = _stage2(stage1_dir).predict_video(live_batch(batch=2))
    assert frames.shape == (2, 8, 3, 64, 64)
    assert frames.min() >= 0.0 and frames.max() <= 1.0


def test_saving_the_imagined_video_keeps_the_actions_and_lays_out_each_executed_step(stage1_dir):
    from lerobot_decowam.evaluation.imagined_video import imagined_timeline

    obs = live_batch(batch=2)
    plain = perturb_paths(_stage2(stage1_dir, n_action_steps=12))
    plain.reset()
    expected = torch.stack([plain.select_action(obs) for _ in range(12)])
    assert plain.last_predicted_latents is None
    imagining = _stage2(stage1_dir, n_action_steps=12, save_predicted_video=True)
    imagining.load_state_dict(plain.state_dict())
    imagining.reset()
    actions = [imagining.select_action(obs)]
    timeline = imagining.last_predicted_latents
    assert timeline.shape == (2, 3, 12, 64, 64)
    actions += [imagining.select_action(obs) for _ in range(11)]
    torch.testing.assert_close(torch.stack(actions), expected, atol=1e-4, rtol=0)
    # 48 actions span 8 predicted frames: steps 0-2 show the current frame, 3-8 the first prediction, ...
    frames = imagining.predict_video(obs)
    torch.testing.assert_close(timeline[:, :, 5], frames[:, 0], atol=1e-5, rtol=0)
    torch.testing.assert_close(timeline[:, :, 11], frames[:, 1], atol=1e-5, rtol=0)
    index = imagined_timeline(torch.arange(9.0).view(1, 9, 1, 1, 1).expand(1, 9, 3, 1, 1), 48, 48)[0, 0, :, 0, 0]
    assert index[:10].tolist() == [0, 0, 0, 1, 1, 1, 1, 1, 1, 2] and index[-1] == 8
    video = imagining.decode_predicted_latents(timeline)
    assert video.dtype == torch.uint8 and video.shape == (12, 64, 128, 3)
    assert torch.equal(video[:, :, 64:], (timeline[1].permute(1, 2, 3, 0) * 255).round().to(torch.uint8))


def test_batched_prediction_matches_one_sample(stage1_dir):
    policy = _stage2(stage1_dir)
    obs = live_batch()
    batched = policy.predict_action_chunk(obs)
    first = {k: v[:1] for k, v in obs.items()}
    torch.testing.assert_close(batched[:1], policy.predict_action_chunk(first), atol=1e-5, rtol=0)


def test_joint_sampler_and_cached_sampler_agree(stage1_dir):
    policy = _stage2(stage1_dir)
    perturb_paths(policy)
    inputs = policy._deployment_inputs(live_batch())
    cached = policy.model.sample_actions(*inputs, **policy._sampling_kwargs())
    _, joint = policy.model.sample_joint(*inputs, num_video_frames=9, **policy._sampling_kwargs())
    torch.testing.assert_close(cached, joint, atol=1e-4, rtol=0)


def test_action_noise_scale_narrows_the_chunks_and_zero_is_deterministic(stage1_dir):
    policy = _stage2(stage1_dir)
    inputs = policy._deployment_inputs(live_batch())

    def chunks(scale: float) -> torch.Tensor:
        policy.config.action_noise_scale = scale
        kwargs = policy._sampling_kwargs()
        return torch.stack([policy.model.sample_actions(*inputs, **{**kwargs, "seed": seed}) for seed in range(4)])

    full, narrow, none = chunks(1.0), chunks(0.25), chunks(0.0)
    assert full.std(dim=0).mean() > 2 * narrow.std(dim=0).mean() > 0
    torch.testing.assert_close(none, none[:1].expand_as(none), atol=0, rtol=0)
    _, joint = policy.model.sample_joint(*inputs, num_video_frames=9, **{**policy._sampling_kwargs(), "seed": 7})
    torch.testing.assert_close(joint, none[0], atol=1e-4, rtol=0)


def test_a_fixed_inference_seed_repeats_the_chunk_and_none_draws_fresh_noise(stage1_dir):
    """With FastWAM's fixed `inference_seed` the same observation gives the same chunk at every
    call; `inference_seed=None` (`--policy.inference_seed=null`) draws new noise for each chunk."""
    policy = _stage2(stage1_dir)
    batch = live_batch()
    assert policy.config.inference_seed is not None
    torch.manual_seed(0)
    first, second = policy.predict_action_chunk(batch), policy.predict_action_chunk(batch)
    torch.testing.assert_close(first, second, atol=0, rtol=0)
    policy.config.inference_seed = None
    fresh = policy.predict_action_chunk(batch)
    assert (fresh - policy.predict_action_chunk(batch)).abs().max() > 1e-3
    assert (fresh - first).abs().max() > 1e-3


def test_actions_are_causal_in_current_frame_state_and_task(stage1_dir):
    policy = _stage2(stage1_dir)
    perturb_paths(policy)
    batch = training_batch()
    changed = copy.deepcopy(batch)
    changed["observation.images.image"][:, 1:] = torch.rand_like(changed["observation.images.image"][:, 1:])
    changed["observation.state"][:, 1:] += 3.0
    changed["action"] += 1.0
    reference = policy.predict_action_chunk(batch)
    assert torch.equal(reference, policy.predict_action_chunk(changed))
    current = copy.deepcopy(batch)
    current["observation.state"][:, 0, 7:10] += 1.0
    assert not torch.allclose(reference, policy.predict_action_chunk(current))

    # Each causal input, changed for one sample, moves that sample's chunk and no other's.
    def frame(b: dict, i: int) -> None:
        b["observation.images.image"][i, 0] = torch.rand_like(b["observation.images.image"][i, 0])

    def task(b: dict, i: int) -> None:
        b["task"][i] = "walk to the door"

    def state(b: dict, i: int) -> None:
        b["observation.state"][i, 0, :7] += 1.0

    for i, change in enumerate((frame, task, state)):
        one = copy.deepcopy(batch)
        change(one, i)
        chunk = policy.predict_action_chunk(one)
        others = [j for j in range(BATCH) if j != i]
        torch.testing.assert_close(chunk[others], reference[others], atol=1e-6, rtol=0, msg=change.__name__)
        assert (chunk[i] - reference[i]).abs().max() > 1e-3, change.__name__


def test_untrained_stage2_computes_the_stage1_function(stage1_dir):
    stage1 = DecowamPolicy.from_pretrained(stage1_dir)
    stage2 = _stage2(stage1_dir)
    obs = live_batch()
    torch.testing.assert_close(stage2.predict_action_chunk(obs), stage1.predict_action_chunk(obs), atol=1e-5, rtol=0)
    torch.manual_seed(3)
    loss1, m1 = stage1.forward(training_batch())
    torch.manual_seed(3)
    loss2, m2 = stage2.forward(training_batch())
    assert m2["loss_video"] == pytest.approx(m1["loss_video"], abs=1e-5)
    assert m2["loss_action"] == pytest.approx(m1["loss_action"], abs=1e-5)


def test_text_encoder_runs_once_per_distinct_prompt(stage1_dir):
    policy = _stage2(stage1_dir)
    calls = []
    encode = policy.prompt_contexts.encoder

    def counting(prompts):
        calls.append(list(prompts))
        return encode(prompts)

    policy.prompt_contexts.encoder = counting
    policy.predict_action_chunk(live_batch())
    policy.predict_action_chunk(live_batch(seed=5))
    assert calls == [["pick up the box", "push the box"]]


def test_precomputed_task_embeddings_replace_the_text_encoder(stage1_dir, tmp_path):
    from lerobot_decowam.language import write_task_embeddings

    obs = live_batch()
    summary = write_task_embeddings(tmp_path, sorted(set(obs["task"])), preset="tiny")
    assert summary["dim"] == 64 and summary["num_tasks"] == 2
    with_encoder = _stage2(stage1_dir)
    without = _stage2(stage1_dir, text_embeddings_path=str(tmp_path))
    assert without.model.text_encoder is None
    torch.testing.assert_close(without.predict_action_chunk(obs), with_encoder.predict_action_chunk(obs))
    with pytest.raises(KeyError, match="no precomputed text embedding"):
        without.predict_action_chunk({**obs, "task": ["an unseen task"] * BATCH})
    # A checkpoint carries its table: it reloads after the dataset's copy is gone.
    without.save_pretrained(tmp_path / "checkpoint")
    shutil.rmtree(tmp_path / "meta")
    reloaded = DecowamPolicy.from_pretrained(tmp_path / "checkpoint")
    assert reloaded.model.text_encoder is None
    torch.testing.assert_close(reloaded.predict_action_chunk(obs), with_encoder.predict_action_chunk(obs))


def test_processor_passes_images_through_and_round_trips_actions():
    config = tiny_config()
    stats = {
        "observation.state": {"mean": torch.arange(14.0), "std": torch.full((14,), 2.0)},
        "action": {"mean": torch.arange(14.0), "std": torch.full((14,), 3.0)},
        "observation.images.image": {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.1)},
    }
    pre, post = make_pre_post_processors(config, dataset_stats=stats)
    image = torch.rand(3, 64, 64)
    action = torch.randn(14)
    out = pre(
        {"observation.images.image": image, "observation.state": torch.arange(14.0), "action": action, "task": "x"}
    )
    assert torch.equal(out["observation.images.image"][0], image)
    torch.testing.assert_close(out["observation.state"][0], torch.zeros(14))
    torch.testing.assert_close(post(out["action"]), action.unsqueeze(0))


def test_fastwam_one_sample_samplers_are_refused_because_they_bypass_the_paths(stage1_dir):
    policy = _stage2(stage1_dir)
    for name in ("infer_action", "infer_joint", "infer"):
        with pytest.raises(NotImplementedError, match="bypasses its paths"):
            getattr(policy.model, name)(prompt="x", input_image=torch.rand(3, 64, 64))
