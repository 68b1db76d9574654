"""One conversion run's options, summary, work folder and JSON records, shared by `convert` and `merge`."""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..hashing import file_sha256
from .episode import EpisodeOptions
from .faults import Thresholds
from .writer import VideoOptions

WORK_DIR = ".armdog"
RESUME_LOG = "resume.json"  # in the work folder: the sources a resumed run converted again


class ConversionError(Exception):
    """Bad arguments or an output folder in a state the requested run cannot continue from."""


@dataclass
class ConvertConfig:
    """All options of one conversion run (see `converters/armdog_to_lerobot.py --help`)."""

    raw_root: Path
    output_root: Path
    repo_id: str
    fps: int = 15
    workers: int = 1
    splits: Path | None = None
    image_size: tuple[int, int] | None = None
    depth: bool = False
    object_in_state: bool = False
    resume: bool = False
    shard: tuple[int, int] | None = None  # (i, n): convert only sources whose hash is i mod n; no merge
    thresholds: Thresholds = field(default_factory=Thresholds)
    video: VideoOptions = field(default_factory=VideoOptions)
    text_encoder: str = "tiny"
    license: str = "cc-by-4.0"
    keep_parts: bool = False

    def episode_options(self, layout: dict | None) -> EpisodeOptions:
        return EpisodeOptions(
            repo_id=self.repo_id,
            fps=self.fps,
            layout=layout,
            image_size=self.image_size,
            depth=self.depth,
            object_in_state=self.object_in_state,
            thresholds=self.thresholds,
            video=self.video,
        )

    def fixed(self) -> dict:
        """Options that every part of one dataset must share."""
        return {
            "repo_id": self.repo_id,
            "fps": self.fps,
            "image_size": list(self.image_size or []) or None,
            "depth": self.depth,
            "object_in_state": self.object_in_state,
            "thresholds": self.thresholds.to_dict(),
            "video": self.video.to_dict(),
        }

    def to_dict(self) -> dict:
        """The run's options as `conversion.json` records them.

        That file is published with the dataset, so no machine's directory layout goes in: the
        raw root is reduced to its folder name, the output root (where the file lives) is left
        out, and the splits file is named with the sha256 of its content.
        """
        d = asdict(self)
        d["raw_root"] = self.raw_root.name if self.raw_root else None
        del d["output_root"]
        d["splits"] = {"file": self.splits.name, "sha256": file_sha256(self.splits)} if self.splits else None
        return d


@dataclass
class Summary:
    """Counts of one run; `converted` and `quarantined` cover every input exactly once."""

    inputs: int
    converted: int
    quarantined: int
    frames: int
    seconds: float
    merged: bool
    reconverted: tuple[str, ...] = ()  # sources converted again because their file changed since
    gone: tuple[str, ...] = ()  # sources with a finished part that are no longer in the raw root

    @property
    def ok(self) -> bool:
        return self.converted > 0


def write_json(path: Path, data) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
    os.replace(tmp, path)


def quarantine_record(
    source: str, reason: str, detail: str, sha256: str | None, duplicate_of: str | None = None
) -> dict:
    record = {"source": source, "reason": reason, "detail": detail, "sha256": sha256}
    if duplicate_of is not None:
        record["duplicate_of"] = duplicate_of
    return record
