"""Shared fixtures: a tiny DECOWAM, its Stage-1 checkpoint, and a small local dataset."""

from __future__ import annotations

import os

# Headless rendering for the simulators; must be set before MuJoCo is imported.
os.environ.setdefault("MUJOCO_GL", "egl")
