"""The main job on an embedded default, end to end on a CPU in a few minutes.

1. write a small raw ARMDOG corpus (synthetic, schema version 1) with a training
   task folder and a held-out `box_val__*` folder;
2. convert it with the ARMDOG converter (splits manifest, integrity records, task embeddings);
   fit the tiny preset's VAE to the frames, so predicted frames decode to images;
3. train Stage 1 (the whole tiny FastWAM backbone) and then Stage 2 (frozen backbone,
   four paths, the converter's precomputed task contexts) through LeRobot's own `lerobot-train`;
4. replay both checkpoints open-loop on the held-out split and print the
   predicted-action error, with a plot of an action chunk and of the predicted frames.

    python examples/demo.py [--output outputs/demo] [--vae-steps 500] [--stage1-steps 300] [--stage2-steps 300]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

REPO_ID = "local/armdog_demo"
TRAIN_FOLDERS = {"box_move": "move the box to the left", "box_push": "push the box forward"}
VAL_FOLDERS = {"box_val__move_01": "move the box to the left"}
SPLITS = {"train": ["box_move", "box_push"], "box_val": ["box_val__*"]}


def write_raw_corpus(raw: Path, episodes_per_folder: int, seconds: float) -> None:
    from lerobot_decowam.armdog.synthetic import write_synthetic_episode

    seed = 0
    for folders in (TRAIN_FOLDERS, VAL_FOLDERS):
        for folder, instruction in folders.items():
            for index in range(episodes_per_folder if folders is TRAIN_FOLDERS else 2):
                write_synthetic_episode(
                    raw / folder / f"ep{index:03d}.hdf5",
                    seconds=seconds,
                    seed=seed,
                    instruction=instruction,
                    camera_shape=(64, 64),
                    legs=True,
                    imu=True,
                    base_pose=True,
                )
                seed += 1


def convert_corpus(raw: Path, dataset: Path, splits_file: Path) -> dict:
    import yaml

    from lerobot_decowam.armdog.convert import ConvertConfig, convert
    from lerobot_decowam.armdog.writer import VideoOptions

    splits_file.write_text(yaml.safe_dump(SPLITS))
    summary = convert(
        ConvertConfig(
            raw_root=raw,
            output_root=dataset,
            repo_id=REPO_ID,
            splits=splits_file,
            video=VideoOptions(vcodec="h264", preset="ultrafast"),
            text_encoder="tiny",
        )
    )
    print(f"converted {summary.converted} of {summary.inputs} raw episodes ({summary.frames} frames at 15 Hz)")
    return json.loads((dataset / "meta" / "armdog" / "splits.json").read_text())


def fit_vae(dataset: Path, output: Path, steps: int) -> Path:
    from lerobot_decowam.backbone.fit_vae import dataset_clips, fit_tiny_vae, save_fitted_vae

    clips = dataset_clips(dataset, REPO_ID, (64, 64), frames=9, stride=6)
    vae, losses = fit_tiny_vae(clips, steps=steps, lr=3e-3)
    final = sum(losses[-20:]) / len(losses[-20:])
    print(f"   VAE reconstruction MSE {losses[0]:.3f} -> {final:.3f} on {len(clips)} clips")
    return save_fitted_vae(vae, clips, output)


def lerobot_train(dataset: Path, output: Path, episodes: list[int], steps: int, *extra: str) -> Path:
    command = [
        sys.executable,
        "-m",
        "lerobot.scripts.lerobot_train",
        f"--dataset.repo_id={REPO_ID}",
        f"--dataset.root={dataset}",
        "--dataset.video_backend=pyav",
        f"--dataset.episodes={json.dumps(episodes)}",
        "--policy.type=decowam",
        "--policy.preset=tiny",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--policy.optimizer_lr=3e-4",
        "--batch_size=4",
        "--num_workers=0",
        f"--steps={steps}",
        f"--save_freq={steps}",
        f"--log_freq={max(1, steps // 5)}",
        "--wandb.enable=false",
        f"--output_dir={output}",
        *extra,
    ]
    print("$ lerobot-train " + " ".join(command[3:]))
    subprocess.run(command, check=True, env={**os.environ, "HF_HUB_OFFLINE": "1"})
    return output / "checkpoints" / "last" / "pretrained_model"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--output", type=Path, default=Path("outputs/demo"))
    parser.add_argument("--episodes-per-folder", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--vae-steps", type=int, default=500)
    parser.add_argument("--stage1-steps", type=int, default=300)
    parser.add_argument("--stage2-steps", type=int, default=300)
    parser.add_argument("--replay-samples", type=int, default=16)
    args = parser.parse_args()
    out = args.output.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    print("1/4 writing raw ARMDOG episodes")
    write_raw_corpus(out / "raw", args.episodes_per_folder, args.seconds)
    print("2/4 converting to a LeRobotDataset, fitting the tiny VAE to its frames")
    dataset = out / "dataset"
    splits = convert_corpus(out / "raw", dataset, out / "splits.yaml")
    train_episodes = splits["splits"]["train"]["episode_indices"]
    val_episodes = splits["splits"]["box_val"]["episode_indices"]
    print(f"   train episodes {train_episodes}, held-out box_val episodes {val_episodes}")

    vae = fit_vae(dataset, out / "tiny_vae", args.vae_steps)
    frozen_vae = ["--policy.vae_kind=pretrained", f"--policy.vae_model_id={vae}"]

    print("3/4 training Stage 1 then Stage 2 with lerobot-train")
    stage1 = lerobot_train(dataset, out / "stage1", train_episodes, args.stage1_steps, *frozen_vae)
    stage2 = lerobot_train(
        dataset,
        out / "stage2",
        train_episodes,
        args.stage2_steps,
        *frozen_vae,
        "--policy.stage=2",
        f"--policy.backbone_path={stage1}",
        # The converter's per-task text contexts: Stage 2 loads no text encoder at all.
        f"--policy.text_embeddings_path={dataset}",
    )

    print("4/4 open-loop replay on the held-out split (the same as decowam-replay --split box_val)")
    from lerobot_decowam.evaluation.protocol import compare

    checkpoints = {"Stage 1 (FastWAM)": stage1, "Stage 2 (DECOWAM)": stage2}
    compare(checkpoints, dataset, REPO_ID, out, split="box_val", samples=args.replay_samples)
    print("\n" + (out / "replay.md").read_text())
    print(f"plots: {out / 'action_chunk.png'}, {out / 'predicted_frames.png'}; metrics: {out / 'replay.json'}")


if __name__ == "__main__":
    main()
