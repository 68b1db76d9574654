"""Immutable split manifests: split name -> task-folder globs -> episode indices and source hashes.

The manifest hash covers, per split, the sorted (episode index, source, sha256) triples and
the globs that selected them, and nothing that varies between runs (no paths, times or
worker counts), so converting the same input again reproduces it bit for bit.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
from pathlib import Path

import yaml


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, except that a mapping key given twice is an error, not a silent overwrite."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"split {key!r} is given twice", key_node.start_mark
                )
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """PyYAML's multi-line report as one clause: the problem and where it is."""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    mark = getattr(exc, "problem_mark", None)
    return problem if mark is None else f"{problem} at line {mark.line + 1}, column {mark.column + 1}"


def load_split_spec(path: Path) -> dict[str, list[str]]:
    """Read a YAML mapping of split name to a list of task-folder glob patterns."""
    try:
        spec = yaml.load(Path(path).read_text(), Loader=_UniqueKeyLoader)
    except OSError as exc:
        raise ValueError(f"--splits {path} cannot be read ({exc.strerror or exc}).") from exc
    except yaml.YAMLError as exc:
        raise ValueError(f"--splits {path} cannot be read as YAML ({_yaml_problem(exc)}).") from exc
    if not isinstance(spec, dict) or not spec:
        raise ValueError(f"--splits {path} must be a non-empty mapping of split name to a list of globs.")
    for name, globs in spec.items():
        if not isinstance(name, str):
            raise ValueError(f"split name {name!r} in {path} must be a string (quote it).")
        if not isinstance(globs, list) or not globs or not all(isinstance(g, str) for g in globs):
            raise ValueError(f"split {name!r} in {path} must map to a non-empty list of glob strings, got {globs!r}.")
    return {name: list(globs) for name, globs in spec.items()}


def check_globs_match(spec: dict[str, list[str]], task_folders: set[str], path: Path) -> None:
    """Raise `ValueError` for a glob that selects none of `task_folders` (a typo would publish an empty split)."""
    for name, globs in spec.items():
        for glob in globs:
            if not any(fnmatch.fnmatchcase(folder, glob) for folder in task_folders):
                raise ValueError(
                    f"split {name!r} in {path}: glob {glob!r} matches no task folder of the raw root "
                    f"(it has {sorted(task_folders)})."
                )


def compute_splits(records: list[dict], spec: dict[str, list[str]]) -> dict:
    """Build the `splits.json` content from integrity records (with `episode_index` assigned)."""
    splits = {}
    for name, globs in spec.items():
        chosen = sorted(
            (r for r in records if any(fnmatch.fnmatchcase(r["task_folder"], g) for g in globs)),
            key=lambda r: r["episode_index"],
        )
        entries = [{"episode_index": r["episode_index"], "source": r["source"], "sha256": r["sha256"]} for r in chosen]
        body = {"globs": globs, "episodes": entries}
        splits[name] = {
            **body,
            "episode_indices": [e["episode_index"] for e in entries],
            "frames": sum(r["frames"] for r in chosen),
            "hash": _hash(body),
        }
    assigned = {i for s in splits.values() for i in s["episode_indices"]}
    unassigned = sorted(r["episode_index"] for r in records if r["episode_index"] not in assigned)
    manifest = {name: splits[name]["hash"] for name in sorted(splits)}
    return {"splits": splits, "unassigned_episode_indices": unassigned, "manifest_hash": _hash(manifest)}


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
