"""`LeggedPickPlace` as a gymnasium environment stepping at the 15 Hz policy rate, for `lerobot-eval`.

Observation: `{"pixels": {"head": (H, W, 3) uint8, "wrist": (H, W, 3) uint8}, "agent_pos":
(14,) float32}`, which LeRobot's `preprocess_observation` maps to `observation.images.head`,
`observation.images.wrist` and `observation.state`. Action: the (14,) project action (see
`interface`), held for `CONTROL_HZ / POLICY_HZ` control steps. With `object_in_state`,
`agent_pos` channels 10-12 hold the cube's position in the base frame. An episode terminates on
success (`info["is_success"]`); `max_episode_steps` (a `gym.make` argument) truncates it.
The reward is the fraction of the task's stages reached so far (`progress`), so LeRobot's
`max_reward` per episode is its final progress and 1 only on success; `info["stages_reached"]`
holds the count.
`reset(seed=s)` gives the same initial layout as recording with seed s.

Success is the last of the ordered stages (`measures.EpisodeMonitor`), so the env's
`is_success` and the stage tables cannot disagree. `measures` sets the thresholds of the
closed-loop measures, `perturbation` an optional seeded base or cube perturbation, and
`episode_records`, a folder, receives `seed_<seed>.json` per episode with its stage times,
completion time, docking, base drift and perturbation (the `progress` tool reads them).

The gymnasium ids `armdog_sim/PickPlace-v0` (transport variant), `armdog_sim/PickPlaceShort-v0`
(short variant) and `armdog_sim/PickPlaceNear-v0` (the short task from nearly one layout) are
registered by `env_config`.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import interface
from .env_config import POLICY_HZ  # importing env_config registers the gymnasium ids
from .measures import EpisodeMonitor, MeasureOptions
from .perturbation import Perturbation, PerturbationOptions
from .task import CAMERAS, CONTROL_HZ, INSTRUCTION, LeggedPickPlace


def write_episode_record(folder: Path, seed: int, record: dict) -> Path:
    """Write `record` as `folder/seed_<seed>.json`, whole: also with several env processes writing."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"seed_{seed:06d}.json"
    partial = path.with_suffix(f".{os.getpid()}.tmp")
    partial.write_text(json.dumps(record, indent=1))
    partial.replace(path)
    return path


class LeggedPickPlaceEnv(gym.Env):
    """Gymnasium wrapper of `LeggedPickPlace` (one robosuite simulation per instance)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": POLICY_HZ}

    def __init__(
        self,
        variant: str = "transport",
        observation_height: int = 96,
        observation_width: int = 128,
        render_mode: str = "rgb_array",
        measures: dict | None = None,
        perturbation: dict | None = None,
        episode_records: str | None = None,
        render_cameras: bool = True,
        object_in_state: bool = False,
    ):
        if render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array', got {render_mode!r}.")
        self.render_mode = render_mode
        # LeRobot's eval reads both from every sub-env; in an async vector env a missing one stops the worker.
        self.task_description = INSTRUCTION
        self.task = variant
        self._size = (int(observation_height), int(observation_width))
        # Without rendering (a privileged controller that never looks) the cameras give black frames.
        self._task = LeggedPickPlace(variant, camera_size=self._size if render_cameras else None)
        self._substeps = CONTROL_HZ // POLICY_HZ
        image = spaces.Box(0, 255, shape=(*self._size, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(
            {
                "pixels": spaces.Dict({name: image for name in CAMERAS}),
                "agent_pos": spaces.Box(-np.inf, np.inf, shape=(interface.DIM,), dtype=np.float32),
            }
        )
        low, high = np.full(interface.DIM, -np.inf), np.full(interface.DIM, np.inf)
        low[interface.ARM], high[interface.ARM] = self._task.arm_joint_range.T
        low[interface.GRIPPER], high[interface.GRIPPER] = 0.0, 1.0
        base_limit = np.array([interface.BASE_SPEED, interface.BASE_SPEED, interface.YAW_RATE])
        low[interface.BASE], high[interface.BASE] = -base_limit, base_limit
        self.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        self._last: dict[str, Any] | None = None
        # Options arrive as dicts: the async vector env pickles its env kwargs into worker processes.
        self._monitor = EpisodeMonitor(MeasureOptions(**(measures or {})), CONTROL_HZ)
        self._perturbation = Perturbation(PerturbationOptions(**(perturbation or {})), CONTROL_HZ)
        self._records = Path(episode_records) if episode_records else None
        self._seed: int | None = None
        self._unrecorded = False
        self._object_in_state = bool(object_in_state)

    def _camera(self, name: str) -> np.ndarray:
        if self._task.camera_size is None:
            return np.zeros((*self._size, 3), dtype=np.uint8)
        return self._task.camera_image(name)

    def _observation(self) -> dict[str, Any]:
        obs = {
            "pixels": {name: self._camera(name) for name in CAMERAS},
            "agent_pos": self._state(),
        }
        self._last = obs
        return obs

    def _state(self) -> np.ndarray:
        state = self._task.state()
        if self._object_in_state:  # as the converter's --object-in-state places the recorded /object stream
            state[interface.OBJECT] = self._task.cube_in_base()
        return state

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        self._write_record()  # an episode cut short by the time limit ends at the next reset
        self._task.reset_episode(episode_seed)
        # Only seeded episodes are recorded: a vector env's autoreset after the last one passes no seed.
        self._seed, self._unrecorded = episode_seed, seed is not None
        self._monitor.reset()
        self._perturbation.reset(episode_seed)
        reached = self._update_monitor()
        return self._observation(), {"is_success": False, "stages_reached": reached}

    def _update_monitor(self) -> int:
        reached = self._task.update_monitor(self._monitor)
        self._perturbation.arm(self._monitor)
        return reached

    def step(self, action: np.ndarray):
        info = self.advance(action, self._substeps)
        return self._observation(), self._monitor.fraction, info["is_success"], False, info

    def advance(self, action: np.ndarray, control_steps: int) -> dict[str, Any]:
        """Hold `action` for `control_steps` steps at `CONTROL_HZ`, without rendering; returns `step`'s info.

        `step` is `advance` for one policy period; the simulated robot (`robot/`) advances by the
        wall-clock time elapsed instead.
        """
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (interface.DIM,):
            raise ValueError(f"action must have shape ({interface.DIM},), got {action.shape}.")
        reached = self._monitor.stages.reached
        for _ in range(control_steps):
            self._perturbation.apply(self._task, self._monitor.stages.steps)
            self._task.apply(action)
            reached = self._update_monitor()
        if self._monitor.success:
            self._write_record()
        return {"is_success": self._monitor.success, "stages_reached": reached}

    def observe(self) -> dict[str, Any]:
        """The current observation (`observation_space`), rendered now."""
        return self._observation()

    @property
    def sim_task(self) -> LeggedPickPlace:
        """The simulation itself, for privileged controllers (the expert); policies get observations only."""
        return self._task

    def episode_record(self) -> dict:
        """The current episode's measures (`measures.EpisodeMonitor.record`) and perturbation."""
        return {
            "seed": self._seed,
            "variant": self.task,
            "control_steps": self._monitor.stages.steps,
            **self._monitor.record(),
            "perturbation": self._perturbation.record(),
        }

    def _write_record(self) -> None:
        if self._records is None or not self._unrecorded:
            return
        self._unrecorded = False
        write_episode_record(self._records, self._seed, self.episode_record())

    def render(self) -> np.ndarray:
        """The latest head camera image, (H, W, 3) uint8."""
        if self._last is None:
            return self._camera("head")
        return self._last["pixels"]["head"]

    def close(self) -> None:
        self._write_record()
        self._task.close()
