"""`decowam-params`: the parameter table of a preset, built on the meta device without downloads."""

from __future__ import annotations

import argparse
import json

from ..params import parameter_table
from ..presets import preset_names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="decowam-params", description=__doc__)
    parser.add_argument("--preset", default="paper", choices=preset_names())
    parser.add_argument("--json", action="store_true", help="print machine-readable JSON")
    args = parser.parse_args(argv)
    table = parameter_table(args.preset)
    if args.json:
        print(json.dumps(table, indent=2))
        return 0
    print(f"{'model':<10}{'total (M)':>14}{'trainable (M)':>16}")
    print(f"{'FastWAM':<10}{table['fastwam_total_m']:>14.2f}{table['fastwam_trainable_m']:>16.2f}")
    print(f"{'DECOWAM':<10}{table['decowam_total_m']:>14.2f}{table['decowam_trainable_m']:>16.2f}")
    print(
        "Stage-2 paths (M): "
        + ", ".join(f"{key[5:-2]} {value:.3f}" for key, value in table.items() if key.startswith("path_"))
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
