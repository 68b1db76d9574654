"""The replay protocol (`decowam-replay`): same samples and noise for every checkpoint, and its metrics."""

from __future__ import annotations

import argparse
import json
import shutil

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_decowam.armdog.splits import compute_splits
from lerobot_decowam.cameras import future_frame_padding
from lerobot_decowam.cli.checkpoint_args import add_checkpoints_on_episodes, checked_checkpoints, episode_list
from lerobot_decowam.cli.replay import main as replay_cli
from lerobot_decowam.cli.start_commands import main as start_commands_cli
from lerobot_decowam.configuration_decowam import DecowamConfig
from lerobot_decowam.evaluation.frame_metrics import SSIM_C1, frame_mse, global_ssim, psnr
from lerobot_decowam.evaluation.lpips_metric import alexnet_weights_path, load_lpips, lpips_distance
from lerobot_decowam.evaluation.protocol import SPLITS_FILE, compare, markdown_table, split_episodes
from lerobot_decowam.evaluation.replay import ReplayResult, replay_samples
from lerobot_decowam.evaluation.start_commands import fit_channel

from ..lerobot_cli import lerobot_train


@pytest.fixture(scope="module")
def checkpoint(toy_dataset, tmp_path_factory):
    path, _ = lerobot_train(toy_dataset, "local/toy", tmp_path_factory.mktemp("replay") / "train", steps=2)
    return path


def test_global_ssim_follows_its_formula():
    frames = torch.rand(2, 3, 3, 16, 16)
    assert torch.allclose(global_ssim(frames, frames), torch.ones(2, 3), atol=1e-6)
    # Constant frames have no variance, so SSIM reduces to its luminance term.
    a, b = torch.full((1, 3, 8, 8), 0.2), torch.full((1, 3, 8, 8), 0.7)
    expected = (2 * 0.2 * 0.7 + SSIM_C1) / (0.2**2 + 0.7**2 + SSIM_C1)
    assert global_ssim(a, b).item() == pytest.approx(expected, rel=1e-5)
    # An inverted frame is anti-correlated with the original: its structure term is negative.
    assert (global_ssim(1 - frames, frames) < 0).all()
    noisy = (frames + 0.05 * torch.randn_like(frames)).clamp(0, 1)
    assert frame_mse(noisy, frames).shape == (2, 3)
    assert torch.allclose(psnr(noisy, frames), -10 * torch.log10(frame_mse(noisy, frames)))


def test_every_checkpoint_sees_the_same_samples_and_noise(checkpoint, toy_dataset, tmp_path):
    out = tmp_path / "replay"
    code = replay_cli(
        ["--dataset-root", str(toy_dataset), "--repo-id", "local/toy", "--episodes", "0,1",
         "--checkpoint", f"first={checkpoint}", "--checkpoint", f"again={checkpoint}",
         "--samples", "3", "--batch-size", "2", "--output", str(out), "--device", "cpu"]
    )  # fmt: skip
    assert code == 0
    record = json.loads((out / "replay.json").read_text())
    assert record["episodes"] == [0, 1] and len(record["indices"]) == 3 and record["indices"][0] == 0
    first, again = record["results"]["first"], record["results"]["again"]
    assert first == again
    assert first["samples"] == 3 and 0 < first["ssim"] <= 1 and first["f_mse"] > 0 and first["a_l2"] > 0
    # The factors cover 7 arm and 3 base channels of 14; the 4 padding channels add the rest.
    assert first["a_mse_arm"] > 0 and first["a_mse_base"] > 0
    assert 7 * first["a_mse_arm"] + 3 * first["a_mse_base"] <= 14 * first["a_mse"] + 1e-9
    table = (out / "replay.md").read_text()
    assert "| again |" in table and "(+0.0%)" in table and "(+0.00 dB)" in table and "A-MSE base" in table
    for picture in ("action_chunk.png", "predicted_frames.png"):
        assert (out / picture).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    other_seed = compare({"first": checkpoint}, toy_dataset, "local/toy", tmp_path / "seed1", episodes=[0, 1],
                         samples=3, batch_size=2, seed=1, with_video=False)  # fmt: skip
    assert other_seed["first"].a_mse != first["a_mse"] and other_seed["first"].f_mse is None


def test_split_is_read_from_the_converters_manifest(tmp_path):
    records = [
        {"episode_index": i, "task_folder": folder, "source": f"{folder}/ep{i}.hdf5", "sha256": str(i), "frames": 10}
        for i, folder in enumerate(["box_move", "box_val__a", "box_val__b"])
    ]
    (tmp_path / SPLITS_FILE).parent.mkdir(parents=True)
    manifest = compute_splits(records, {"train": ["box_move"], "box_val": ["box_val__*"]})
    (tmp_path / SPLITS_FILE).write_text(json.dumps(manifest))
    episodes, digest = split_episodes(tmp_path, "box_val")
    assert episodes == [1, 2] and digest == manifest["splits"]["box_val"]["hash"]
    with pytest.raises(ValueError, match=r"Split 'val' is not in .* it holds \['box_val', 'train'\]"):
        split_episodes(tmp_path, "val")
    with pytest.raises(ValueError, match="pass --episodes instead"):
        split_episodes(tmp_path / "elsewhere", "box_val")


def test_bad_requests_get_one_sentence(checkpoint, toy_dataset, tmp_path, capsys):
    other = tmp_path / "other"
    shutil.copytree(checkpoint, other)
    config = json.loads((other / "config.json").read_text())
    config["output_features"]["action"]["shape"] = [7]
    (other / "config.json").write_text(json.dumps(config))
    base = ["--dataset-root", str(toy_dataset), "--repo-id", "local/toy", "--output", str(tmp_path / "out")]
    assert replay_cli([*base, "--episodes", "0", "--checkpoint", f"a={checkpoint}", "--checkpoint", f"b={other}"]) == 2
    error = capsys.readouterr().err
    assert "'b'" in error and "action feature shape must be (14,), got (7,)" in error and error.count("\n") == 1

    config.update(action_dim=7, arm_indices=list(range(7)), base_indices=[])
    for expert in ("action_dit_config", "video_dit_config"):
        config[expert]["action_dim"] = 7
    (other / "config.json").write_text(json.dumps(config))
    assert replay_cli([*base, "--episodes", "0", "--checkpoint", f"a={checkpoint}", "--checkpoint", f"b={other}"]) == 2
    error = capsys.readouterr().err
    assert "Checkpoints 'a' and 'b' differ in their output features" in error and error.count("\n") == 1

    assert replay_cli([*base, "--episodes", "0,7", "--checkpoint", str(checkpoint)]) == 2
    assert "Episodes [7] are not in the dataset" in capsys.readouterr().err

    assert replay_cli([*base, "--split", "box_val", "--checkpoint", str(checkpoint)]) == 2
    assert "pass --episodes instead" in capsys.readouterr().err

    assert replay_cli([*base, "--episodes", "0", "--checkpoint", f"gone={tmp_path / 'gone'}"]) == 2
    assert "Checkpoint 'gone'" in capsys.readouterr().err
    assert replay_cli([*base, "--episodes", "0", "--checkpoint", f"folder={tmp_path}"]) == 2
    assert "has no config.json; expected a pretrained_model folder" in capsys.readouterr().err
    elsewhere = ["--dataset-root", str(tmp_path / "none"), "--repo-id", "local/toy", "--output", str(tmp_path / "out")]
    assert replay_cli([*elsewhere, "--episodes", "0", "--checkpoint", str(checkpoint)]) == 2
    assert "is not a LeRobotDataset: it has no meta/info.json" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_episode_lists_take_ranges_and_checkpoint_names_must_differ(capsys):
    assert episode_list("0-2, 5,7-8") == [0, 1, 2, 5, 7, 8]
    with pytest.raises(argparse.ArgumentTypeError, match="integers or ranges like 0-79"):
        episode_list("0-x")
    parser = argparse.ArgumentParser(prog="score")
    add_checkpoints_on_episodes(parser, "data")
    common = ["--dataset-root", "d", "--repo-id", "r", "--episodes", "0-1"]
    args = parser.parse_args([*common, "--checkpoint", "a=p1", "--checkpoint", "p2"])
    assert checked_checkpoints(parser, args) == {"a": "p1", "p2": "p2"}
    args = parser.parse_args([*common, "--checkpoint", "a=p1", "--checkpoint", "a=p2"])
    with pytest.raises(SystemExit):
        checked_checkpoints(parser, args)
    assert "each --checkpoint needs its own name" in capsys.readouterr().err


def test_samples_whose_chunk_is_mostly_padding_are_left_out(toy_dataset):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset("local/toy", root=toy_dataset)
    end = int(dataset.meta.episodes["dataset_to_index"][0])
    everything = replay_samples(dataset, [0], 1000)
    assert everything[-1] == end - 1
    # A 48-step chunk that starts past `end - 24` would be more than half padding.
    kept = replay_samples(dataset, [0], 1000, horizon=48)
    assert kept[0] == 0 and kept[-1] == end - 1 - 24


def test_future_frames_past_the_episode_end_are_not_scored():
    config = DecowamConfig(preset="tiny", action_dim=14, proprio_dim=0, arm_indices=list(range(14)), base_indices=[])
    config.set_dataset_feature_metadata(
        {"observation.images.head": {"dtype": "video"}, "observation.images.wrist": {"dtype": "video"}}
    )
    head = torch.tensor([[False, False, True], [False, False, False]])
    wrist = torch.tensor([[False, False, False], [False, True, True]])
    batch = {"observation.images.head": torch.zeros(2, 3), "observation.images.head_is_pad": head,
             "observation.images.wrist_is_pad": wrist}  # fmt: skip
    assert torch.equal(future_frame_padding(batch, config), head | wrist)
    assert not future_frame_padding({"observation.images.head": torch.zeros(2, 3)}, config).any()


def test_lpips_is_unavailable_without_alexnet_weights_and_computed_with_them(tmp_path, monkeypatch):
    import torchvision

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch"))
    model, why = load_lpips()
    assert model is None and "not on disk" in why and str(alexnet_weights_path()) in why
    result = ReplayResult(samples=1, a_mse=1.0, a_mae=1.0, a_l2=1.0, a_mse_mean_action=1.0, f_mse=0.1,
                          psnr=10.0, ssim=0.5, lpips_unavailable=why)  # fmt: skip
    table = markdown_table({"model": result}, 1)
    assert "| n/a |" in table and f"LPIPS is unavailable: {why}." in table

    # Any AlexNet weights file at torchvision's cache path is loaded from disk, without the network.
    alexnet_weights_path().parent.mkdir(parents=True)
    torch.save(torchvision.models.alexnet().state_dict(), alexnet_weights_path())
    model, why = load_lpips()
    assert why is None
    frames = torch.rand(2, 3, 3, 64, 64)
    assert torch.allclose(lpips_distance(model, frames, frames), torch.zeros(2, 3), atol=1e-6)
    distance = lpips_distance(model, frames, torch.rand(2, 3, 3, 64, 64))
    assert distance.shape == (2, 3) and (distance > 0).all()


def test_checkpoints_with_other_chunks_and_statistics_are_scored_in_the_datasets_units(
    checkpoint, toy_dataset, tmp_path
):
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    short = tmp_path / "short"
    shutil.copytree(checkpoint, short)
    config = json.loads((short / "config.json").read_text())
    config["action_horizon"] = config["n_action_steps"] = 24
    (short / "config.json").write_text(json.dumps(config))
    # The same weights, but normalizing with other statistics than the dataset's.
    shifted = tmp_path / "shifted"
    shutil.copytree(checkpoint, shifted)
    shift = {"mean": torch.full((14,), 0.5), "std": torch.full((14,), 2.0)}
    stats = {key: dict(shift) for key in ("observation.state", "action")}
    for pipeline in make_pre_post_processors(PreTrainedConfig.from_pretrained(shifted), dataset_stats=stats):
        pipeline.save_pretrained(shifted)
    checkpoints = {"first": checkpoint, "short": short, "shifted": shifted}
    results = compare(checkpoints, toy_dataset, "local/toy", tmp_path / "out", episodes=[0, 1], samples=3,
                      batch_size=3, with_video=False)  # fmt: skip
    record = json.loads((tmp_path / "out" / "replay.json").read_text())
    assert record["scored_steps"] == 24
    assert len(record["statistics_notes"]) == 1 and record["statistics_notes"][0].startswith("'shifted' was trained")
    assert "the first 24 actions of each chunk" in (tmp_path / "out" / "replay.md").read_text()
    # The mean-action scale is the dataset's for every checkpoint; predictions differ with the statistics.
    assert len({r.a_mse_mean_action for r in results.values()}) == 1
    assert results["shifted"].a_mse != results["first"].a_mse


def test_an_act_checkpoint_is_scored_on_actions_only(checkpoint, toy_dataset, tmp_path):
    act, _ = lerobot_train(
        toy_dataset, "local/toy", tmp_path / "act", "--policy.type=act", "--policy.pretrained_backbone_weights=null",
        "--policy.chunk_size=32", "--policy.n_action_steps=32", steps=2, policy="act",
    )  # fmt: skip
    results = compare({"DECOWAM": checkpoint, "ACT": act}, toy_dataset, "local/toy", tmp_path / "out",
                      episodes=[0], samples=2, batch_size=2)  # fmt: skip
    assert results["ACT"].f_mse is None and results["DECOWAM"].f_mse is not None
    assert results["ACT"].a_mse > 0 and results["ACT"].a_mse_arm is not None
    assert json.loads((tmp_path / "out" / "replay.json").read_text())["scored_steps"] == 32
    assert "| ACT |" in (tmp_path / "out" / "replay.md").read_text()


def test_the_replay_command_runs_in_a_fresh_interpreter(checkpoint, toy_dataset, tmp_path):
    """`decowam-replay` must register the policy types itself: nothing else imports DECOWAM's config first."""
    import subprocess
    import sys

    from ..lerobot_cli import ENV

    result = subprocess.run(
        [sys.executable, "-m", "lerobot_decowam.cli.replay", "--dataset-root", str(toy_dataset), "--repo-id",
         "local/toy", "--episodes", "0", "--checkpoint", f"tiny={checkpoint}", "--samples", "2", "--no-video",
         "--output", str(tmp_path / "out")],
        capture_output=True, text=True, env=ENV, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr[-3000:]
    assert "| tiny |" in result.stdout


def test_start_command_fit_measures_how_much_of_the_recorded_spread_is_followed():
    recorded = np.array([-0.1, 0.0, 0.05, 0.1, 0.2])
    followed = fit_channel("base_vy", 0.5 * recorded + 0.1, recorded)
    assert followed.gain == pytest.approx(0.5) and followed.correlation == pytest.approx(1.0)
    assert followed.bias == pytest.approx(0.1 - 0.5 * recorded.mean())
    assert followed.predicted_std == pytest.approx(0.5 * recorded.std())
    ignored = fit_channel("base_vy", np.full(5, -0.08), recorded)
    assert ignored.gain == 0 and ignored.correlation == 0 and ignored.bias == pytest.approx(-0.08 - recorded.mean())
    opposed = fit_channel("base_vy", -recorded, recorded)
    assert opposed.gain == pytest.approx(-1.0) and opposed.correlation == pytest.approx(-1.0)
    with pytest.raises(ValueError, match="same in every episode"):
        fit_channel("base_wz", recorded, np.full(5, 0.1))


def test_start_commands_fit_each_varied_base_channel_at_the_episodes_first_frames(checkpoint, toy_dataset, tmp_path):
    out = tmp_path / "start"
    code = start_commands_cli(
        ["--dataset-root", str(toy_dataset), "--repo-id", "local/toy", "--episodes", "0-1",
         "--checkpoint", f"first={checkpoint}", "--checkpoint", f"again={checkpoint}",
         "--steps", "5", "--output", str(out), "--device", "cpu"]
    )  # fmt: skip
    assert code == 0
    record = json.loads((out / "start_commands.json").read_text())
    assert record["episodes"] == [0, 1] and record["steps"] == 5
    # The toy episodes differ in base_vx only: base_vy and base_wz start alike and are left out.
    assert record["constant_channels"] == ["base_vy", "base_wz"]
    assert [f["channel"] for f in record["fits"]["first"]] == ["base_vx"]
    assert record["fits"]["first"] == record["fits"]["again"]  # the same noise for every checkpoint
    dataset = LeRobotDataset("local/toy", root=toy_dataset)
    starts = dataset.meta.episodes["dataset_from_index"]
    expected = [float(torch.stack([dataset[int(s) + k]["action"][7] for k in range(5)]).mean()) for s in starts]
    predicted, recorded = record["commands"]["first"]["base_vx"]
    assert recorded == pytest.approx(expected, abs=1e-6) and len(predicted) == 2
    assert "| first | base_vx |" in (out / "start_commands.md").read_text()
    assert (out / "start_commands.png").stat().st_size > 0


def test_start_commands_refuse_what_they_cannot_fit(checkpoint, toy_dataset, tmp_path, capsys):
    common = ["--dataset-root", str(toy_dataset), "--repo-id", "local/toy", "--output", str(tmp_path / "o")]
    assert start_commands_cli([*common, "--episodes", "0", "--checkpoint", str(checkpoint)]) == 2
    assert "at least two episodes" in capsys.readouterr().err
    assert start_commands_cli([*common, "--episodes", "0-1", "--checkpoint", f"x={tmp_path}"]) == 2
    assert "has no config.json" in capsys.readouterr().err
    assert start_commands_cli([*common, "--episodes", "0-9", "--checkpoint", str(checkpoint)]) == 2
    assert "are not in" in capsys.readouterr().err
