"""`--set FIELD=JSON`: a DECOWAM config field on the command line of the project's own tools."""

from __future__ import annotations

import argparse
import json


def config_override(text: str) -> tuple[str, object]:
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"--set {text!r} must be FIELD=JSON, e.g. optimizer_lr=3e-4.")
    try:
        return name, json.loads(value)
    except json.JSONDecodeError:
        return name, value  # a bare string, e.g. preset=small
