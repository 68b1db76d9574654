"""`decowam-cache-latents`: encode a dataset's clips with the policy's frozen VAE once (see `backbone/latent_cache.py`).

    decowam-cache-latents --dataset-root DATA --repo-id NAME --set preset=tiny --set 'image_size=[64,128]'

Pass the same policy fields as to `lerobot-train` (those that decide the VAE, the image size and
the frames); then train with `--policy.latent_cache=<the printed file>`. A cache of the same
latents already in the dataset is reused (`--rebuild` encodes again).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata
from lerobot.policies.factory import make_policy

from ..backbone.latent_cache import build_latent_cache
from ..configuration_decowam import DecowamConfig, DecowamConfigError
from .overrides import config_override


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="decowam-cache-latents", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--dataset-root", required=True, type=Path)
    parser.add_argument("--repo-id", required=True)
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--set", dest="overrides", action="append", default=[], type=config_override)
    parser.add_argument("--rebuild", action="store_true", help="encode again even if a matching cache exists")
    args = parser.parse_args(argv)
    fields = {"preset": "tiny", "device": "cpu", "push_to_hub": False, **dict(args.overrides)}
    try:
        config = DecowamConfig(**fields)
        policy = make_policy(config, ds_meta=LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root))
        path = build_latent_cache(
            policy, args.dataset_root, args.repo_id, batch_size=args.batch_size, rebuild=args.rebuild
        )
    except (ValueError, TypeError, DecowamConfigError, FileNotFoundError) as exc:
        print(f"decowam-cache-latents: {exc}", file=sys.stderr)
        return 2
    print(f"Wrote {path}; train with --policy.latent_cache={path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
