"""The converter's aligned output of a natively recorded episode against the simulator's true state.

A raw episode recorded with `native_rates` has every stream at its own jittered rate; the converter
(`armdog.episode.align_episode`) interpolates the measured streams and holds the commands onto its
15 Hz grid. At each grid time the simulator's state and the command in force are known (`TrueState`),
so every aligned value has an exact reference.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import interface
from .native_rates import TrueState

CHANNELS = {"arm": interface.ARM, "gripper": slice(interface.GRIPPER, interface.GRIPPER + 1), "base": interface.BASE}


def alignment_errors(raw_path: Path, truth: TrueState, fps: int = 15) -> dict[str, float]:
    """Largest and RMS |aligned - true| per channel group of the state (`state_<group>_max`, `_rms`),
    the largest of the action (`action_max`), the grid's length (`frames`) and the rate the converter
    measured for each stream (`rate_<stream>_hz`).

    Units are the state's: rad for the arm, the [0, 1] opening for the gripper, m/s and rad/s for the base.
    """
    from lerobot_decowam.armdog.episode import EpisodeOptions, align_episode
    from lerobot_decowam.armdog.schema import read_episode

    options = EpisodeOptions(repo_id="local/check", fps=fps)
    grid, arrays, _, record = align_episode(read_episode(Path(raw_path)), options)
    state_error = np.abs(arrays["observation.state"] - truth.state_at(grid))
    action_error = np.abs(arrays["action"] - truth.command_at(grid))
    errors: dict[str, float] = {"frames": float(len(grid))}
    for group, channels in CHANNELS.items():
        errors[f"state_{group}_max"] = float(state_error[:, channels].max())
        errors[f"state_{group}_rms"] = float(np.sqrt((state_error[:, channels] ** 2).mean()))
    errors["action_max"] = float(action_error.max())
    for stream, stats in record["streams"].items():
        errors[f"rate_{stream.replace('/', '_')}_hz"] = stats["rate_hz"]
    return errors
