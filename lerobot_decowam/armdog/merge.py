"""Join finished parts (from one run or several shards) into the final LeRobotDataset.

Episode indices follow the sources' sorted relative paths, so the same input gives the same
indices whatever the number of workers or shards. The merge is also where cross-shard
duplicates are found, every input is accounted for exactly once, and `meta/armdog/` is
written.
"""

from __future__ import annotations

import contextlib
import json
import logging
import shutil
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from lerobot.datasets.aggregate import aggregate_datasets

from . import __version__
from .conversion_run import RESUME_LOG, WORK_DIR, ConversionError, ConvertConfig, Summary, quarantine_record, write_json
from .episode import RECORD_NAME

logger = logging.getLogger(__name__)
META_DIR = Path("meta") / "armdog"


@dataclass
class _Work:
    """What one work folder holds: its inputs, finished parts and quarantine records, and its resume log."""

    run: dict
    sources: list[str]
    parts: list[tuple[dict, Path]]
    quarantine: list[dict]
    reconverted: list[str]
    gone: list[str]  # sources with a record here that its latest run no longer found


def _load_work(work: Path) -> _Work:
    """Read `work`; records of sources missing from its latest inputs are left out and listed in `gone`."""
    run = json.loads((work / "run.json").read_text())
    sources: list[str] = []
    for f in sorted((work / "inputs").glob("*.json")):
        sources.extend(json.loads(f.read_text()))
    present = set(sources)
    parts = [(json.loads(p.read_text()), p.parent) for p in sorted(work.glob(f"parts/*/{RECORD_NAME}"))]
    quarantine = [json.loads(p.read_text()) for p in sorted(work.glob("quarantine/*.json"))]
    gone = sorted({r["source"] for r, _ in parts} | {q["source"] for q in quarantine} - present)
    log = work / RESUME_LOG
    return _Work(
        run=run,
        sources=sources,
        parts=[(r, root) for r, root in parts if r["source"] in present],
        quarantine=[q for q in quarantine if q["source"] in present],
        reconverted=json.loads(log.read_text())["reconverted"] if log.exists() else [],
        gone=gone,
    )


def merge_parts(shard_roots: list[Path], config: ConvertConfig, started: float | None = None) -> Summary:
    """Merge the parts under each `<root>/.armdog/` into `config.output_root` and write `meta/armdog/`."""
    started = time.perf_counter() if started is None else started
    out = config.output_root
    inputs: set[str] = set()
    parts: list[tuple[dict, Path]] = []
    quarantine: list[dict] = []
    runs, reconverted, gone = [], set(), set()
    for root in shard_roots:
        work = root / WORK_DIR
        if not (work / "run.json").exists():
            raise ConversionError(f"{root} holds no conversion work folder {WORK_DIR}/ to merge.")
        loaded = _load_work(work)
        inputs.update(loaded.sources)
        parts.extend(loaded.parts)
        quarantine.extend(loaded.quarantine)
        runs.append(loaded.run)
        reconverted.update(loaded.reconverted)
        gone.update(loaded.gone)
    gone -= inputs  # a source another shard still has is not gone
    for source in sorted(gone):
        logger.warning("left out %s: its raw file is gone since it was converted.", source)
    for run in runs[1:]:
        if run["fixed"] != runs[0]["fixed"] or run["layout"] != runs[0]["layout"]:
            raise ConversionError("the shards were converted with different options or layouts; they cannot be merged.")

    # Cross-shard duplicates: keep the earliest source of each recording.
    parts.sort(key=lambda item: item[0]["source"])
    kept, seen = [], {}
    for record, root in parts:
        if record["fingerprint"] in seen:
            quarantine.append(
                quarantine_record(
                    record["source"],
                    "duplicate",
                    f"same recording as {seen[record['fingerprint']]} (identical stream timestamps and values).",
                    record["sha256"],
                    seen[record["fingerprint"]],
                )
            )
        else:
            seen[record["fingerprint"]] = record["source"]
            kept.append((record, root))
    for i, (record, _) in enumerate(kept):
        record["episode_index"] = i
    index_of = {r["source"]: r["episode_index"] for r, _ in kept}
    for q in quarantine:
        if q["reason"] == "duplicate":
            q["duplicate_of_episode_index"] = index_of.get(q.get("duplicate_of"))
    quarantine.sort(key=lambda q: q["source"])
    _check_accounting(inputs, [r for r, _ in kept], quarantine)

    if kept:
        tmp = out / WORK_DIR / "merged"
        if tmp.exists():
            shutil.rmtree(tmp)
        with in_memory_episode_metadata(), deferred_appends():
            aggregate_datasets(
                repo_ids=[config.repo_id] * len(kept),
                aggr_repo_id=config.repo_id,
                roots=[root for _, root in kept],
                aggr_root=tmp,
            )
        for name in ("data", "videos", "meta"):
            if (out / name).exists():
                shutil.rmtree(out / name)
            if (tmp / name).exists():
                shutil.move(str(tmp / name), str(out / name))
        shutil.rmtree(tmp)
        with contextlib.suppress(OSError):  # a shard root's work folder holds its parts still
            (out / WORK_DIR).rmdir()
    meta = out / META_DIR
    meta.mkdir(parents=True, exist_ok=True)
    records = [r for r, _ in kept]
    _write_jsonl(meta / "integrity.jsonl", records)
    _write_jsonl(meta / "quarantine.jsonl", quarantine)

    splits = None
    if config.splits is not None and records:
        from .splits import compute_splits, load_split_spec

        splits = compute_splits(records, load_split_spec(config.splits))
        write_json(meta / "splits.json", splits)
    embeddings = None
    tasks = sorted({r["instruction"] for r in records})
    if config.text_encoder != "none" and records:
        from lerobot_decowam.language import write_task_embeddings

        embeddings = write_task_embeddings(out, tasks, preset=config.text_encoder)
    frames = sum(r["frames"] for r in records)
    summary = Summary(
        len(inputs),
        len(records),
        len(quarantine),
        frames,
        time.perf_counter() - started,
        merged=True,
        reconverted=tuple(sorted(reconverted & inputs)),
        gone=tuple(sorted(gone)),
    )
    conversion = {
        "converter": "lerobot_decowam.armdog",
        "converter_version": __version__,
        "raw_schema_version": 1,
        # The options the episodes were converted with (a `--merge-shards` command repeats none of them).
        "arguments": {**config.to_dict(), **runs[0]["fixed"]},
        "layout": runs[0]["layout"],
        "counts": {
            "inputs": len(inputs),
            "converted": len(records),
            "quarantined": len(quarantine),
            "frames": frames,
            "tasks": len(tasks),
            "quarantine_by_reason": dict(sorted(Counter(q["reason"] for q in quarantine).items())),
        },
        "text_embeddings": embeddings,
        "splits_manifest_hash": splits["manifest_hash"] if splits else None,
        # What resuming changed: sources converted again because their file changed, and finished
        # sources left out because their file is gone. Both empty for a run that was not resumed.
        "resume": {"reconverted": list(summary.reconverted), "sources_gone": list(summary.gone)},
        "seconds": round(summary.seconds, 3),
    }
    write_json(meta / "conversion.json", conversion)
    if records:
        from .datasheet import write_dataset_card

        write_dataset_card(out, records, quarantine, conversion, splits, config.license)
    if not config.keep_parts:
        for root in shard_roots:
            shutil.rmtree(root / WORK_DIR, ignore_errors=True)
    return summary


@contextlib.contextmanager
def in_memory_episode_metadata():
    """Within the block, LeRobot loads a dataset's episode metadata straight into memory.

    `aggregate_datasets` opens every part's metadata; LeRobot's `load_episodes` goes through
    `datasets.Dataset.from_parquet`, which converts each part's one-row episodes file into an
    Arrow cache on disk first. A part's episode table is a few kilobytes, so reading it with
    pyarrow gives the same `datasets.Dataset` (same columns, same features, `stats/*`
    columns left out as LeRobot does) without the cache.
    """
    import datasets
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets import dataset_metadata
    from lerobot.datasets.utils import EPISODES_DIR

    original = dataset_metadata.load_episodes

    def load_episodes(local_dir: Path) -> datasets.Dataset:
        paths = sorted((Path(local_dir) / EPISODES_DIR).glob("*/*.parquet"))
        if not paths:
            return original(local_dir)  # LeRobot's own error
        tables = [pq.read_table(p) for p in paths]
        table = tables[0] if len(tables) == 1 else pa.concat_tables(tables, promote_options="default")
        table = table.select([name for name in table.column_names if not name.startswith("stats/")])
        return datasets.Dataset(datasets.table.InMemoryTable(table))

    dataset_metadata.load_episodes = load_episodes
    try:
        yield
    finally:
        dataset_metadata.load_episodes = original


@dataclass
class _Queued:
    """What is queued for one merged file: parquet frames or the videos to append, and their size in MB."""

    megabytes: float = 0.0
    frames: list = field(default_factory=list)
    videos: list[Path] = field(default_factory=list)
    one_row_group_per_episode: bool = False


@contextlib.contextmanager
def deferred_appends():
    """Within the block, `aggregate_datasets` writes each merged data, episodes and video file once.

    LeRobot appends every source to the current merged file by rewriting that file (parquet:
    read it, concatenate, write it; mp4: remux it together with the source), so the cost of
    each part grows with what is already merged, up to the file-size limits. Here the appends
    are queued per merged file and written when the block exits: one parquet write of the
    concatenated frames, with LeRobot's writer, and one stream-copy concatenation of all of
    the file's videos. Rotation still follows LeRobot's size limits, measured on the queued
    sources (the sum of their sizes); chunk and file indices and timestamp offsets are
    computed by LeRobot as before. When the block raises, the queued appends are dropped
    (the merge folder is incomplete then and rebuilt by the next merge).
    """
    from lerobot.datasets import aggregate

    names = ("append_or_create_parquet_file", "concatenate_video_files", "get_file_size_in_mb")
    original = {name: getattr(aggregate, name) for name in names}
    queued: dict[Path, _Queued] = {}

    def append_or_create_parquet_file(df, src_path, idx, max_mb, chunk_size, default_path, **options):
        # `aggregate` passes every option by keyword; image tables keep LeRobot's own path (and its errors).
        aggr_root = options.get("aggr_root")
        if options.get("contains_images", False) or aggr_root is None:
            return original["append_or_create_parquet_file"](
                df, src_path, idx, max_mb, chunk_size, default_path, **options
            )
        concatenate = options.get("concatenate", True)
        one_row_group_per_episode = options.get("one_row_group_per_episode", False)
        src_mb = aggregate.get_parquet_file_size_in_mb(src_path)
        path = aggr_root / default_path.format(chunk_index=idx["chunk"], file_index=idx["file"])
        if path in queued and (not concatenate or queued[path].megabytes + src_mb >= max_mb):
            idx["chunk"], idx["file"] = aggregate.update_chunk_file_indices(idx["chunk"], idx["file"], chunk_size)
            path = aggr_root / default_path.format(chunk_index=idx["chunk"], file_index=idx["file"])
        entry = queued.setdefault(Path(path), _Queued(one_row_group_per_episode=one_row_group_per_episode))
        entry.frames.append(df)
        entry.megabytes += src_mb
        return idx, (idx["chunk"], idx["file"])

    def concatenate_video_files(input_video_paths, output_video_path, overwrite=True, compatibility_check=False):
        first, *rest = [Path(p) for p in input_video_paths]
        if first != Path(output_video_path) or not overwrite:  # not an append: LeRobot's own call
            return original["concatenate_video_files"](
                input_video_paths, output_video_path, overwrite=overwrite, compatibility_check=compatibility_check
            )
        entry = queued.setdefault(first, _Queued(megabytes=original["get_file_size_in_mb"](first)))
        for path in rest:
            entry.videos.append(path)
            entry.megabytes += original["get_file_size_in_mb"](path)

    def get_file_size_in_mb(file_path):
        entry = queued.get(Path(file_path))
        return original["get_file_size_in_mb"](file_path) if entry is None else entry.megabytes

    for name, replacement in zip(
        names, (append_or_create_parquet_file, concatenate_video_files, get_file_size_in_mb), strict=True
    ):
        setattr(aggregate, name, replacement)
    try:
        yield
    finally:
        for name, fn in original.items():
            setattr(aggregate, name, fn)
    for path, entry in queued.items():
        if entry.videos:
            original["concatenate_video_files"]([path, *entry.videos], path, compatibility_check=True)
        elif entry.frames:
            import pandas as pd

            df = entry.frames[0] if len(entry.frames) == 1 else pd.concat(entry.frames, ignore_index=True)
            path.parent.mkdir(parents=True, exist_ok=True)
            if entry.one_row_group_per_episode:
                aggregate.to_parquet_one_row_group_per_episode(df, path)
            else:
                df.to_parquet(path)


def _check_accounting(inputs: set[str], records: list[dict], quarantine: list[dict]) -> None:
    """Every input is in exactly one of the two logs; anything else is a converter bug."""
    converted = [r["source"] for r in records]
    rejected = [q["source"] for q in quarantine]
    both = set(converted) & set(rejected)
    missing = inputs - set(converted) - set(rejected)
    repeated = [s for s, n in Counter(converted + rejected).items() if n > 1]
    if both or missing or repeated:
        raise RuntimeError(
            f"accounting failed: missing {sorted(missing)}, in both logs {sorted(both)}, repeated {sorted(repeated)}."
        )


def _write_jsonl(path: Path, rows: list[dict]) -> None:
    path.write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
