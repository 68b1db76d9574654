"""Batch conversion: scan, convert episodes in worker processes, resume, shard, then merge.

Work state lives under `<output_root>/.armdog/`: `run.json` (the options a resume must
match), `parts/<key>/` (one finished one-episode dataset per converted source, complete
once it holds its integrity record) and `quarantine/<key>.json` (one record per rejected
source). A resumed run hashes every source that already has one of the two: one whose file
still has the recorded sha256 is kept, one whose file changed is converted again (and listed
in `resume.json`), so nothing unchanged is redone and nothing stale is published. `merge_parts`
then joins the parts of the sources still present, in source order, into the final dataset.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import multiprocessing as mp
import shutil
import time
import zlib
from pathlib import Path

from tqdm import tqdm

from . import __version__
from .conversion_run import (  # noqa: F401  (ConversionError, ConvertConfig and Summary: this module's API)
    RESUME_LOG,
    WORK_DIR,
    ConversionError,
    ConvertConfig,
    Summary,
    quarantine_record,
    write_json,
)
from .episode import RECORD_NAME, EpisodeOptions, convert_episode, task_folder
from .merge import merge_parts
from .rejection import Rejected
from .scan import ScanResult, majority_layout, mark_duplicates, part_key, scan_file, sha256_or_none
from .schema import find_raw_files

logger = logging.getLogger(__name__)


def in_shard(source: str, shard: tuple[int, int] | None) -> bool:
    return shard is None or zlib.crc32(source.encode()) % shard[1] == shard[0]


def _quiet_encoders() -> None:
    import av

    av.logging.set_level(av.logging.ERROR)
    logging.getLogger("lerobot").setLevel(logging.WARNING)


def _scan_task(raw_root: str, path: str, depth: bool) -> ScanResult:
    return scan_file(Path(raw_root), Path(path), depth)


def _convert_task(raw_root: str, scan: ScanResult, work: str, options: EpisodeOptions) -> tuple[str, dict]:
    """Worker entry point: ("ok", record) or ("rejected", quarantine record); never raises for bad input."""
    _quiet_encoders()
    part = Path(work) / "parts" / part_key(scan.source)
    try:
        record = convert_episode(Path(raw_root) / scan.source, scan.source, part, options, scan.fingerprint)
        return "ok", record
    except Rejected as rej:
        return "rejected", quarantine_record(scan.source, rej.reason, rej.detail, _sha256(raw_root, scan))
    except Exception as exc:  # bad bytes deep inside a file surface as arbitrary library errors
        detail = f"conversion failed ({type(exc).__name__}: {exc})."
        return "rejected", quarantine_record(scan.source, "unreadable", detail, _sha256(raw_root, scan))


def _sha256(raw_root: str | Path, scan: ScanResult) -> str | None:
    """The scan's sha256, or the file's now (the scan hashes only the files it rejects)."""
    return scan.sha256 if scan.sha256 is not None else sha256_or_none(Path(raw_root) / scan.source)


def _hash_task(raw_root: str, source: str) -> tuple[str, str | None]:
    return source, sha256_or_none(Path(raw_root) / source)


def _finished_record(work: Path, source: str) -> tuple[Path, dict] | None:
    """(path, record) of `source`'s finished part or quarantine record in `work`, if it has one."""
    key = part_key(source)
    for path in (work / "parts" / key / RECORD_NAME, work / "quarantine" / f"{key}.json"):
        if path.exists():
            return path, json.loads(path.read_text())
    return None


def drop_changed_sources(work: Path, raw_root: Path, sources: list[str], pool: cf.Executor | None) -> list[str]:
    """Remove the finished part or quarantine record of every source whose file changed since; returns them.

    A source changed when its sha256 now differs from the one its record holds (a record of an
    unreadable file holds none). Its part is deleted, so this run converts it again, and it is
    added to the work folder's `RESUME_LOG` for `conversion.json`.
    """
    finished = {source: found for source in sources if (found := _finished_record(work, source)) is not None}
    jobs = [(str(raw_root), source) for source in finished]
    changed = []
    hashes = tqdm(_map(pool, _hash_task, jobs), total=len(jobs), desc="re-check", unit="file", leave=False)
    for source, sha256 in sorted(hashes):
        path, record = finished[source]
        if sha256 == record.get("sha256"):
            continue
        tqdm.write(
            f"converting {source} again: the file changed since it was "
            f"{'converted' if path.name == RECORD_NAME else 'quarantined'} "
            f"(sha256 {str(record.get('sha256'))[:12]} then, {str(sha256)[:12]} now)."
        )
        if path.name == RECORD_NAME:
            shutil.rmtree(path.parent)
        else:
            path.unlink()
        changed.append(source)
    if changed:
        log = work / RESUME_LOG
        before = json.loads(log.read_text())["reconverted"] if log.exists() else []
        write_json(log, {"reconverted": sorted(set(before) | set(changed))})
    return changed


def _prepare_workdir(config: ConvertConfig) -> Path:
    out = config.output_root
    work = out / WORK_DIR
    entries = (
        [p for p in out.iterdir() if not (config.shard is not None and p.name == WORK_DIR)] if out.exists() else []
    )
    if entries and not config.resume:
        raise ConversionError(
            f"--output-root {out} is not empty; pass --resume to continue a run or choose a new folder."
        )
    if config.resume and (out / "meta" / "armdog" / "conversion.json").exists() and not work.exists():
        raise ConversionError(f"--output-root {out} holds a finished conversion; there is nothing to resume.")
    work.mkdir(parents=True, exist_ok=True)
    return work


def _noop() -> None:
    return None


def _pool(workers: int) -> cf.Executor | None:
    """Worker processes, forked where the platform allows (no re-import of torch and LeRobot per worker).

    The workers are started at once, before any progress-bar thread exists in this process.
    """
    if workers <= 1:
        return None
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context(method), initializer=_quiet_encoders)
    for fut in [pool.submit(_noop) for _ in range(workers)]:
        fut.result()
    return pool


def _map(pool: cf.Executor | None, fn, jobs: list[tuple]):
    """Yield fn(*job) results as they complete (in-process when `pool` is None)."""
    if pool is None:
        for job in jobs:
            yield fn(*job)
        return
    futures = [pool.submit(fn, *job) for job in jobs]
    for fut in cf.as_completed(futures):
        yield fut.result()


def raw_files(raw_root: Path) -> list[Path]:
    """Every episode file under `raw_root`; raises `ConversionError` when there is none."""
    if not raw_root.is_dir():
        raise ConversionError(f"--raw-root {raw_root} is not a directory.")
    files = find_raw_files(raw_root)
    if not files:
        raise ConversionError(
            f"--raw-root {raw_root} holds no episode files; expected <task_folder>/<episode>.hdf5 (or .h5) below it."
        )
    return files


def scan_sources(config: ConvertConfig, pool: cf.Executor | None) -> tuple[list[str], list[ScanResult]]:
    """Sources of this run (shard applied) and their scan results in source order."""
    files = [p for p in raw_files(config.raw_root) if in_shard(p.relative_to(config.raw_root).as_posix(), config.shard)]
    sources = [p.relative_to(config.raw_root).as_posix() for p in files]
    jobs = [(str(config.raw_root), str(p), config.depth) for p in files]
    results = list(tqdm(_map(pool, _scan_task, jobs), total=len(jobs), desc="scan", unit="file", leave=False))
    return sources, sorted(results, key=lambda r: r.source)


def convert(config: ConvertConfig) -> Summary:
    """Run a conversion; returns its summary. Raises `ConversionError` for bad arguments only."""
    if config.fps <= 0:
        raise ConversionError(f"--fps must be a positive integer, got {config.fps}.")
    if config.workers < 1:
        raise ConversionError(f"--workers must be at least 1, got {config.workers}.")
    # Before the output folder is created: an empty input or a bad splits file writes nothing.
    files = raw_files(config.raw_root)
    if config.splits is not None:
        from .splits import check_globs_match, load_split_spec

        folders = {task_folder(p.relative_to(config.raw_root).as_posix()) for p in files}
        try:
            check_globs_match(load_split_spec(config.splits), folders, config.splits)
        except ValueError as exc:
            raise ConversionError(str(exc)) from exc
    work = _prepare_workdir(config)
    _quiet_encoders()
    started = time.perf_counter()
    pool = _pool(config.workers)
    try:
        sources, scans = scan_sources(config, pool)
        mark_duplicates(scans)
        run_path = work / "run.json"
        previous = json.loads(run_path.read_text()) if run_path.exists() else None
        if previous is not None and previous["fixed"] != config.fixed():
            raise ConversionError(
                f"the options differ from the interrupted run's ({previous['fixed']}); resume with the same options."
            )
        layout = previous["layout"] if previous else majority_layout(scans)
        write_json(run_path, {"fixed": config.fixed(), "layout": layout, "shard": config.shard, "version": __version__})
        write_json(work / "inputs" / f"{_shard_name(config.shard)}.json", sources)
        if previous is not None:
            drop_changed_sources(work, config.raw_root, sources, pool)

        todo = []
        for scan in scans:
            key = part_key(scan.source)
            if (work / "parts" / key / RECORD_NAME).exists() or (work / "quarantine" / f"{key}.json").exists():
                continue
            if scan.reason is not None:
                sha256 = _sha256(config.raw_root, scan)
                record = quarantine_record(scan.source, scan.reason, scan.detail, sha256, scan.duplicate_of)
                _save_quarantine(work, record)
                continue
            todo.append(scan)
        options = config.episode_options(layout)
        jobs = [(str(config.raw_root), scan, str(work), options) for scan in todo]
        frames = 0
        bar = tqdm(total=len(jobs), desc="convert", unit="episode")
        for status, record in _map(pool, _convert_task, jobs):
            if status == "ok":
                frames += record["frames"]
            else:
                _save_quarantine(work, record)
            elapsed = max(time.perf_counter() - started, 1e-9)
            bar.set_postfix(frames=frames, fps=f"{frames / elapsed:.1f}")
            bar.update(1)
        bar.close()
    finally:
        if pool is not None:
            pool.shutdown()

    if config.shard is not None:
        converted = sum((work / "parts" / part_key(source) / RECORD_NAME).exists() for source in sources)
        quarantined = sum((work / "quarantine" / f"{part_key(source)}.json").exists() for source in sources)
        return Summary(len(sources), converted, quarantined, frames, time.perf_counter() - started, merged=False)

    return merge_parts([config.output_root], config, started=started)


def _shard_name(shard: tuple[int, int] | None) -> str:
    return "all" if shard is None else f"shard-{shard[0]:03d}-of-{shard[1]:03d}"


def _save_quarantine(work: Path, record: dict) -> None:
    tqdm.write(f"quarantined {record['source']}: {record['reason']}: {record['detail']}")
    write_json(work / "quarantine" / f"{part_key(record['source'])}.json", record)
