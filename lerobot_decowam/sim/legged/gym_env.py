"""`LeggedPickPlace` as a gymnasium environment stepping at the 15 Hz policy rate, for `lerobot-eval`.

Observation: `{"pixels": {"head": (H, W, 3) uint8, "wrist": (H, W, 3) uint8}, "agent_pos":
(14,) float32}`, which LeRobot's `preprocess_observation` maps to `observation.images.head`,
`observation.images.wrist` and `observation.state`. Action: the (14,) project action (see
`interface`), held for `CONTROL_HZ / POLICY_HZ` control steps. An episode terminates on
success (`info["is_success"]`); `max_episode_steps` (a `gym.make` argument) truncates it.
The reward is the fraction of the task's stages reached so far (`progress`), so LeRobot's
`max_reward` per episode is its final progress and 1 only on success; `info["stages_reached"]`
holds the count.
`reset(seed=s)` gives the same initial layout as recording with seed s.

The gymnasium ids `armdog_sim/PickPlace-v0` (transport variant), `armdog_sim/PickPlaceShort-v0`
(short variant) and `armdog_sim/PickPlaceNear-v0` (the short task from nearly one layout) are
registered by `env_config`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import interface
from .env_config import POLICY_HZ  # importing env_config registers the gymnasium ids
from .progress import StageTracker
from .task import CAMERAS, CONTROL_HZ, INSTRUCTION, LeggedPickPlace


class LeggedPickPlaceEnv(gym.Env):
    """Gymnasium wrapper of `LeggedPickPlace` (one robosuite simulation per instance)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": POLICY_HZ}

    def __init__(
        self,
        variant: str = "transport",
        observation_height: int = 96,
        observation_width: int = 128,
        render_mode: str = "rgb_array",
    ):
        if render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be 'rgb_array', got {render_mode!r}.")
        self.render_mode = render_mode
        # LeRobot's eval reads both from every sub-env; in an async vector env a missing one stops the worker.
        self.task_description = INSTRUCTION
        self.task = variant
        self._size = (int(observation_height), int(observation_width))
        self._task = LeggedPickPlace(variant, camera_size=self._size)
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
        self._progress = StageTracker()

    def _observation(self) -> dict[str, Any]:
        obs = {
            "pixels": {name: self._task.camera_image(name) for name in CAMERAS},
            "agent_pos": self._task.state(),
        }
        self._last = obs
        return obs

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(2**31 - 1))
        self._task.reset_episode(episode_seed)
        self._progress.reset()
        reached = self._progress.update(self._task.stage_conditions())
        return self._observation(), {"is_success": False, "stages_reached": reached}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (interface.DIM,):
            raise ValueError(f"action must have shape ({interface.DIM},), got {action.shape}.")
        for _ in range(self._substeps):
            self._task.apply(action)
            conditions = self._task.stage_conditions()
            reached = self._progress.update(conditions)
        success = conditions[-1]  # `is_success` now, whatever the order the stages were reached in
        info = {"is_success": success, "stages_reached": reached}
        return self._observation(), self._progress.fraction, success, False, info

    def render(self) -> np.ndarray:
        """The latest head camera image, (H, W, 3) uint8."""
        if self._last is None:
            return self._task.camera_image("head")
        return self._last["pixels"]["head"]

    def close(self) -> None:
        self._task.close()
