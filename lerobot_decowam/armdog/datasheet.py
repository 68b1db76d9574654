"""The dataset card `README.md`: a datasheet (Gebru et al., 2021) filled from the converted data."""

from __future__ import annotations

from collections import Counter
from pathlib import Path


def _rates(records: list[dict]) -> dict[str, float]:
    rates: dict[str, list[float]] = {}
    for r in records:
        for name, s in r["streams"].items():
            rates.setdefault(name, []).append(s["rate_hz"])
    return {name: sorted(v)[len(v) // 2] for name, v in sorted(rates.items())}


def render_dataset_card(
    records: list[dict], quarantine: list[dict], conversion: dict, splits: dict | None, license_id: str
) -> str:
    """Markdown text of the card; every number comes from `records`, `quarantine` and `conversion`."""
    args = conversion["arguments"]
    fps = args["fps"]
    frames = sum(r["frames"] for r in records)
    tasks = Counter(r["instruction"] for r in records)
    folders = Counter(r["task_folder"] for r in records)
    reasons = Counter(q["reason"] for q in quarantine)
    repaired = sum(s["frames_repaired"] for r in records for s in r["streams"].values())
    dropped = sum(s["samples_dropped"] for r in records for s in r["streams"].values())
    sim = sum(1 for r in records if r["attributes"].get("sim"))
    success = [r["attributes"]["success"] for r in records if "success" in r["attributes"]]
    staleness = max((v for r in records for v in r["max_camera_staleness_s"].values()), default=0.0)
    cameras = ", ".join(conversion["layout"]["cameras"]) if conversion.get("layout") else "-"
    optional = ", ".join(conversion["layout"]["optional"]) if conversion.get("layout") else ""
    emb = conversion.get("text_embeddings")
    lines = [
        "---",
        f"license: {license_id}",
        "task_categories:\n- robotics",
        "tags:\n- LeRobot\n- armdog\n- mobile-manipulation",
        "---",
        f"# {args['repo_id']}",
        "",
        f"**License:** `{license_id}`",
        "",
        "## Motivation",
        "Legged mobile manipulation data in which video, whole-body state and commands, and language are "
        "synchronised in one training unit, so that base motion, arm motion and camera ego-motion can be "
        "modelled separately (the ARMDOG model interface).",
        "",
        "## Composition",
        f"- Episodes: {len(records)}; frames: {frames}; minutes: {frames / fps / 60:.2f} at {fps} fps.",
        f"- Tasks (instructions): {len(tasks)}; task folders: {len(folders)}.",
        f"- Cameras: {cameras}. Optional streams: {optional or 'none'}.",
        "- `observation.state` / `action`: 14-D (arm 0-5, gripper 6, base vx, vy, wz 7-9, padding 10-13, always zero).",
        "",
        "| task folder | episodes |",
        "|---|---|",
        *[f"| {k or '(root)'} | {v} |" for k, v in sorted(folders.items())],
        "",
        "## Collection",
        f"- Simulated episodes: {sim} of {len(records)}. Success recorded for {len(success)} episodes, "
        f"{sum(success)} successful.",
        "- Median measured stream rates (Hz): " + ", ".join(f"{k} {v:.1f}" for k, v in _rates(records).items()) + ".",
        "",
        "## Preprocessing",
        f"Raw HDF5 streams (ARMDOG raw schema version 1) were aligned to a uniform {fps} Hz grid over the time "
        "all streams cover: measured signals interpolated linearly (joint angles unwrapped, quaternions "
        "normalised), commands and camera frames held from the latest sample at or before each grid time.",
        f"- Samples dropped (repeated, frozen, non-finite): {dropped}; frames produced by gap repair: {repaired}.",
        f"- Largest camera staleness: {staleness * 1000:.1f} ms.",
        f"- Quarantined files: {len(quarantine)}"
        + (" (" + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items())) + ")" if reasons else "")
        + ".",
        "- Per-episode integrity records: `meta/armdog/integrity.jsonl`; rejected files with reasons: "
        "`meta/armdog/quarantine.jsonl`; run arguments and converter version: `meta/armdog/conversion.json`.",
        "",
        "## Uses",
        "Training and evaluating world-action models and policies for whole-body mobile manipulation, e.g. "
        "`lerobot-train --dataset.repo_id=<id> --dataset.root=<dir> --dataset.episodes='[...]'` with the "
        "episode indices of a split from `meta/armdog/splits.json`."
        + (
            f" Precomputed instruction embeddings: {emb.get('encoder', '?')}, dimension {emb.get('dim', '?')}."
            if isinstance(emb, dict)
            else ""
        ),
        "The padding channels 10-13 are constant zero; their normalisation statistics have zero spread.",
        "",
        "## Distribution",
        f"LeRobotDataset v3 written with LeRobot's writer. License: `{license_id}`.",
    ]
    if splits:
        lines += [
            "",
            "| split | episodes | frames |",
            "|---|---|---|",
            *[f"| {n} | {len(s['episode_indices'])} | {s['frames']} |" for n, s in splits["splits"].items()],
            "",
            f"Split manifest hash: `{splits['manifest_hash']}`.",
        ]
    lines += [
        "",
        "## Maintenance",
        f"Converted by `lerobot_decowam.armdog` {conversion['converter_version']}. Re-running the converter on the "
        "same raw files reproduces the split manifest hash; report problems on the project's issue tracker.",
        "",
    ]
    return "\n".join(lines)


def write_dataset_card(
    root: Path, records: list[dict], quarantine: list[dict], conversion: dict, splits: dict | None, license_id: str
) -> Path:
    path = root / "README.md"
    path.write_text(render_dataset_card(records, quarantine, conversion, splits, license_id))
    return path
