"""Building the latent cache: clips decoded sample by sample against each episode's frames decoded once.

    python benchmarks/bench_latent_cache.py --dataset-root DATA --repo-id NAME [--episodes 4] [--rounds 3] \
        [--set action_horizon=24 --set num_video_frames=25]

On the first `--episodes` episodes of the dataset, with the policy fields given (`--set`, as for
`decowam-cache-latents`), times in alternating rounds: loading every index's clips through
`LeRobotDataset` with the policy's delta timestamps (how the cache was built before
`latent_cache.episode_clips`, and how training without a cache loads them), loading them with
`episode_clips`, and encoding them with the policy's VAE. Prints seconds per index (medians over
rounds) and the whole build's ratio, (decoding + encoding) before over after.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import interleaved_medians  # noqa: E402


def main() -> None:
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.datasets.feature_utils import get_delta_indices
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy

    from lerobot_decowam.backbone.latent_cache import episode_clips
    from lerobot_decowam.cameras import camera_video
    from lerobot_decowam.cli.overrides import config_override
    from lerobot_decowam.configuration_decowam import DecowamConfig

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset-root", required=True, type=Path)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--episodes", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--set", dest="overrides", action="append", default=[], type=config_override)
    args = parser.parse_args()
    torch.set_num_threads(1)  # the two loaders are single-threaded; so is the encoder, for a fair share
    fields = {"preset": "tiny", "image_size": [64, 128], "device": "cpu", "push_to_hub": False, **dict(args.overrides)}
    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root)
    policy = make_policy(DecowamConfig(**fields), ds_meta=meta)
    config = policy.config
    deltas = resolve_delta_timestamps(config, meta)
    per_sample = LeRobotDataset(args.repo_id, root=args.dataset_root, delta_timestamps=deltas, video_backend="pyav")
    plain = LeRobotDataset(args.repo_id, root=args.dataset_root, video_backend="pyav")
    offsets = get_delta_indices(deltas, meta.fps)
    cameras = sorted(config.image_features)
    episodes = range(args.episodes)
    indices = [
        i for e in episodes for i in range(meta.episodes[e]["dataset_from_index"], meta.episodes[e]["dataset_to_index"])
    ]
    batches = [batch for e in episodes for _, batch in episode_clips(plain, cameras, offsets, e, args.batch_size)]

    def decode_per_sample() -> None:
        for i in indices:
            per_sample[i]

    def decode_per_episode() -> None:
        for e in episodes:
            for _ in episode_clips(plain, cameras, offsets, e, args.batch_size):
                pass

    @torch.no_grad()
    def encode() -> None:
        for batch in batches:
            policy.model._encode_video_latents(camera_video(batch, config).to(policy.model.torch_dtype))

    medians = interleaved_medians(
        {"per sample": decode_per_sample, "per episode": decode_per_episode, "encode": encode},
        repeats=args.rounds,
        warmup=1,
    )
    per_index = {name: seconds / len(indices) for name, seconds in medians.items()}
    before = per_index["per sample"] + per_index["encode"]
    after = per_index["per episode"] + per_index["encode"]
    frames = len(offsets[cameras[0]])
    print(f"{len(indices)} indices, {frames} frames a clip, {len(cameras)} cameras")
    print("| step | ms per index |")
    print("|---|---:|")
    print(f"| decode, sample by sample (`LeRobotDataset`) | {1e3 * per_index['per sample']:.1f} |")
    print(f"| decode, each episode once (`episode_clips`) | {1e3 * per_index['per episode']:.1f} |")
    print(f"| encode (VAE) | {1e3 * per_index['encode']:.1f} |")
    print(f"whole build: {1e3 * before:.1f} -> {1e3 * after:.1f} ms per index, {before / after:.2f}x")
    print(json.dumps({"indices": len(indices), "frames": frames, "seconds_per_index": per_index}))


if __name__ == "__main__":
    main()
