"""Checkpoint averaging: a loadable checkpoint whose weights are the mean of its sources'."""

from __future__ import annotations

import json
import shutil

import pytest
import torch

from lerobot_decowam.cli.average_checkpoints import main as average_main
from lerobot_decowam.modeling_decowam import DecowamPolicy
from lerobot_decowam.weight_averaging import AveragingError, average_checkpoints, last_checkpoints

from .conftest import live_batch, perturb_paths, tiny_config


def _moved_copy(stage1_dir, path, seed: int):
    """A checkpoint of the same configuration with every trainable backbone weight moved."""
    policy = DecowamPolicy.from_pretrained(stage1_dir)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for parameter in policy.parameters():
            if parameter.requires_grad:
                parameter.add_(0.1 * torch.randn(parameter.shape, generator=generator))
    policy.save_pretrained(path)
    return path


def _parameters(path) -> dict[str, torch.Tensor]:
    return {name: p.detach().clone() for name, p in DecowamPolicy.from_pretrained(path).named_parameters()}


def test_the_average_loads_and_holds_the_mean_of_every_weight(stage1_dir, tmp_path):
    sources = [stage1_dir, _moved_copy(stage1_dir, tmp_path / "b", 1), _moved_copy(stage1_dir, tmp_path / "c", 2)]
    out = average_checkpoints(sources, tmp_path / "mean")
    weights = [_parameters(s) for s in sources]
    averaged = _parameters(out)
    moved = 0
    for name, value in averaged.items():
        expected = torch.stack([w[name] for w in weights]).mean(dim=0)
        torch.testing.assert_close(value, expected, rtol=0, atol=1e-6, msg=name)
        moved += not torch.equal(value, weights[-1][name])
    assert moved > 0, "the average is the last checkpoint: nothing was averaged"
    assert json.loads((out / "averaged_from.json").read_text())["mean_of"] == [str(s) for s in sources]
    policy = DecowamPolicy.from_pretrained(out)
    assert torch.isfinite(policy.predict_action_chunk(live_batch())).all()
    # ... and is a Stage-2 backbone: Stage 2 freezes the averaged weights.
    stage2 = dict(DecowamPolicy(tiny_config(stage=2, backbone_path=str(out))).named_parameters())
    backbone = [name for name in averaged if name in stage2 and not name.startswith("model.paths.")]
    assert backbone and all(torch.equal(stage2[name], averaged[name]) for name in backbone)


def test_stage2_path_checkpoints_average_into_a_stage2_checkpoint(stage1_dir, tmp_path):
    config = dict(stage=2, backbone_path=str(stage1_dir))
    for name, seed in (("a", 0), ("b", 1)):
        torch.manual_seed(seed)
        perturb_paths(DecowamPolicy(tiny_config(**config))).save_pretrained(tmp_path / name)
    average_checkpoints([tmp_path / "a", tmp_path / "b"], tmp_path / "mean")
    first, second, averaged = (
        dict(DecowamPolicy.from_pretrained(tmp_path / n).model.paths.named_parameters()) for n in ("a", "b", "mean")
    )
    for name, value in averaged.items():
        torch.testing.assert_close(value, (first[name] + second[name]) / 2, rtol=0, atol=1e-6, msg=name)


def test_a_resumed_runs_checkpoints_average_with_those_before_the_resume(stage1_dir, tmp_path):
    """After `--resume`, LeRobot writes the run's own folder into `pretrained_path`: still one run."""
    resumed = _moved_copy(stage1_dir, tmp_path / "resumed", 1)
    config = json.loads((resumed / "config.json").read_text())
    (resumed / "config.json").write_text(json.dumps({**config, "pretrained_path": str(tmp_path / "run")}))
    out = average_checkpoints([stage1_dir, resumed], tmp_path / "mean")
    assert json.loads((out / "config.json").read_text())["pretrained_path"] == str(tmp_path / "run")  # the last's


def test_checkpoints_of_other_runs_or_files_are_refused_with_one_sentence(stage1_dir, tmp_path):
    other = tmp_path / "other"
    DecowamPolicy(tiny_config(num_inference_steps=4)).save_pretrained(other)
    with pytest.raises(AveragingError, match="another configuration.*num_inference_steps"):
        average_checkpoints([stage1_dir, other], tmp_path / "out")
    with pytest.raises(AveragingError, match="at least two"):
        average_checkpoints([stage1_dir], tmp_path / "out")
    with pytest.raises(AveragingError, match="already exists"):
        average_checkpoints([stage1_dir, stage1_dir], other)
    broken = tmp_path / "broken"
    shutil.copytree(stage1_dir, broken)
    (broken / "model.safetensors").write_bytes(b"not a safetensors file")
    with pytest.raises(AveragingError, match="not a readable safetensors file"):
        average_checkpoints([stage1_dir, broken], tmp_path / "out")
    (broken / "config.json").write_text("{")
    with pytest.raises(AveragingError, match="config.json is not valid JSON"):
        average_checkpoints([stage1_dir, broken], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_the_cli_averages_a_runs_last_checkpoints(stage1_dir, tmp_path, capsys):
    run = tmp_path / "run"
    for step, seed in (("001000", 1), ("002000", 2), ("003000", 3)):
        _moved_copy(stage1_dir, run / "checkpoints" / step / "pretrained_model", seed)
    assert [p.parent.name for p in last_checkpoints(run, 2)] == ["002000", "003000"]
    assert average_main(["--run", str(run), "--last", "2", "--output", str(tmp_path / "mean")]) == 0
    sources = json.loads((tmp_path / "mean" / "averaged_from.json").read_text())["mean_of"]
    assert [s.split("/")[-2] for s in sources] == ["002000", "003000"]
    assert average_main(["--run", str(run), "--last", "4", "--output", str(tmp_path / "more")]) == 2
    assert "holds 3 numbered checkpoints; 4 were asked for" in capsys.readouterr().err
