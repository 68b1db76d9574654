"""The cheap first pass: validate and fingerprint every raw file before converting any.

Knowing every file's content fingerprint up front is what lets duplicates be quarantined
consistently whatever the number of workers, and knowing every layout lets the dataset's
feature set be chosen before the first episode is written.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from ..hashing import file_sha256
from .rejection import Rejected
from .schema import read_episode, recording_fingerprint


@dataclass
class ScanResult:
    """What the first pass learned about one raw file; `reason` is set when it is rejected."""

    source: str  # path relative to the raw root, POSIX separators
    sha256: str | None = None  # rejected files only; the conversion hashes the accepted ones
    fingerprint: str | None = None
    layout: dict | None = None
    instruction: str | None = None
    reason: str | None = None
    detail: str | None = None
    duplicate_of: str | None = None


def part_key(source: str) -> str:
    """Stable directory name of a source's part dataset and records."""
    return hashlib.sha1(source.encode()).hexdigest()[:16]


def scan_file(raw_root: Path, path: Path, with_depth: bool) -> ScanResult:
    """Validate and fingerprint one file; never raises for bad input.

    Only a rejected file is hashed here (its quarantine record needs the sha256); the hash of
    a file that passes is computed by the conversion while the episode is encoded, so no
    file is read in full before the first episode starts.
    """
    source = path.relative_to(raw_root).as_posix()
    result = ScanResult(source)
    try:
        with open(path, "rb") as fh:
            fh.read(1)
    except OSError as exc:
        result.reason, result.detail = "unreadable", f"cannot read the file ({exc})."
        return result
    try:
        episode = read_episode(path)
    except Rejected as rej:
        result.reason, result.detail = rej.reason, rej.detail
        result.sha256 = sha256_or_none(path)
        return result
    try:
        result.fingerprint = recording_fingerprint(episode)
        result.layout = episode.layout(with_depth)
        result.instruction = episode.instruction
    finally:
        episode.close()
    return result


def sha256_or_none(path: Path) -> str | None:
    try:
        return file_sha256(path)
    except OSError:
        return None


def mark_duplicates(results: list[ScanResult], seen: dict[str, str] | None = None) -> None:
    """Mark every result whose fingerprint matches an earlier one (in source order) as a duplicate.

    `seen` maps fingerprints already accepted (for example by other shards) to their source.
    """
    seen = dict(seen or {})
    for r in sorted(results, key=lambda r: r.source):
        if r.reason is not None or r.fingerprint is None:
            continue
        if r.fingerprint in seen:
            r.reason, r.duplicate_of = "duplicate", seen[r.fingerprint]
            r.detail = f"same recording as {seen[r.fingerprint]} (identical stream timestamps and values)."
        else:
            seen[r.fingerprint] = r.source


def majority_layout(results: list[ScanResult]) -> dict | None:
    """The most common layout among accepted files; ties go to the earliest source."""
    layouts = [r.layout for r in sorted(results, key=lambda r: r.source) if r.reason is None]
    if not layouts:
        return None
    counts = Counter(repr(sorted_layout(x)) for x in layouts)
    best = max(counts.values())
    for layout in layouts:
        if counts[repr(sorted_layout(layout))] == best:
            return layout
    return None


def sorted_layout(layout: dict) -> dict:
    return {
        "robot_type": layout["robot_type"],
        "cameras": dict(sorted(layout["cameras"].items())),
        "optional": sorted(layout["optional"]),
    }
