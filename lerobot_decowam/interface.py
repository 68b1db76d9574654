"""An embodiment's interface to DECOWAM: action and state widths and which action channels are base or arm.

The converter names ARMDOG's channels (`arm_0`..`arm_5`, `gripper`, `base_vx`, `base_vy`, `base_wz`,
`pad_0`..`pad_3`); LeRobot datasets of other robots name theirs too (ALOHA's joints, PushT's two
motors). The base channels are those named as base velocity; every other named channel that is
not padding belongs to the arm. Without names, a 14-D action is read as ARMDOG's and any other
width as an arm alone, with no base.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from lerobot.utils.constants import ACTION, OBS_STATE

INTERFACE_FIELDS = ("action_dim", "proprio_dim", "arm_indices", "base_indices")
ARMDOG_DIM = 14
ARMDOG_ARM_INDICES = [0, 1, 2, 3, 4, 5, 6]
ARMDOG_BASE_INDICES = [7, 8, 9]
BASE_CHANNEL_NAMES = ("base_vx", "base_vy", "base_wz")
PADDING_PREFIX = "pad_"


@dataclass(frozen=True)
class Interface:
    """Widths and channel roles; `proprio_dim` is None without a state input."""

    action_dim: int
    proprio_dim: int | None
    arm_indices: list[int]
    base_indices: list[int]
    names: list[str] | None = None

    def describe(self, config) -> str:
        """One line: the config's widths and roles, and where the unset ones came from."""
        source = "the action's names" if self.names else "the widths (no channel names)"
        state = "no state" if config.proprio_dim is None else f"{config.proprio_dim}-D state"
        return (
            f"{config.action_dim}-D action, {state}; arm channels {config.arm_indices}, base channels "
            f"{config.base_indices or 'none (no mobile base)'}; roles read from {source}"
        )


def channel_roles(width: int, names: list[str] | None) -> tuple[list[int], list[int]]:
    """(arm indices, base indices) of an action with `width` channels named `names` (or unnamed)."""
    if names is None or len(names) != width:
        if width == ARMDOG_DIM:
            return list(ARMDOG_ARM_INDICES), list(ARMDOG_BASE_INDICES)
        return list(range(width)), []
    base = [i for i, name in enumerate(names) if name in BASE_CHANNEL_NAMES]
    arm = [i for i, name in enumerate(names) if name not in BASE_CHANNEL_NAMES and not name.startswith(PADDING_PREFIX)]
    return arm, base


def _names(feature: dict[str, Any]) -> list[str] | None:
    """A dataset feature's channel names: a list, or a one-entry mapping to a list (older datasets)."""
    names = feature.get("names")
    if isinstance(names, dict) and len(names) == 1:
        names = next(iter(names.values()))
    return [str(name) for name in names] if isinstance(names, list) else None


def interface_from_dataset(features: dict[str, dict[str, Any]]) -> Interface:
    """The interface a LeRobotDataset's `meta/info.json` features describe."""
    if ACTION not in features:
        raise ValueError(f"the dataset has no `{ACTION}` feature; DECOWAM predicts actions.")
    action = features[ACTION]
    width = int(action["shape"][0])
    names = _names(action)
    arm, base = channel_roles(width, names)
    state = int(features[OBS_STATE]["shape"][0]) if OBS_STATE in features else None
    return Interface(width, state, arm, base, names if names is not None and len(names) == width else None)


def _width(feature) -> int:
    """The channel count of a `PolicyFeature` or of its JSON form."""
    shape = feature.shape if hasattr(feature, "shape") else feature["shape"]
    return int(shape[0])


def interface_from_features(input_features: dict | None, output_features: dict | None) -> Interface:
    """The interface given policy features describe, or ARMDOG's for what they leave out."""
    action = (output_features or {}).get(ACTION)
    state = (input_features or {}).get(OBS_STATE)
    width = _width(action) if action is not None else ARMDOG_DIM
    arm, base = channel_roles(width, None)
    proprio = _width(state) if state is not None else (ARMDOG_DIM if input_features is None else None)
    return Interface(width, proprio, arm, base)
