"""`--env.type=armdog_sim`: LeRobot's environment config for the simulated legged manipulator.

Imported at plugin discovery, so it must stay light: it names the gym module and ids as
strings and never imports robosuite. It also registers the gymnasium ids, with the env class
as a lazy entry point: every process that loads this config then knows them, including the
worker processes of LeRobot's asynchronous vector env (`--eval.batch_size` > 1), which
unpickle the config but never import `gym_env` themselves.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from .interface import CAMERAS, DIM  # numpy only
from .measures import MeasureOptions  # numpy only
from .perturbation import PerturbationOptions  # numpy only

POLICY_HZ = 15
NAMESPACE = "armdog_sim"
TASKS = {"PickPlace-v0": "transport", "PickPlaceShort-v0": "short", "PickPlaceNear-v0": "near"}
DEFAULT_MAX_STEPS = 300  # 20 s; the expert needs about 13 s


def register_envs() -> None:
    """Register every task id under the `armdog_sim` namespace (idempotent; imports no simulator)."""
    for name, variant in TASKS.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in gym.registry:
            gym.register(
                id=env_id,
                entry_point="lerobot_decowam.sim.legged.gym_env:LeggedPickPlaceEnv",
                max_episode_steps=DEFAULT_MAX_STEPS,
                kwargs={"variant": variant},
            )


@EnvConfig.register_subclass("armdog_sim")
@dataclass
class ArmdogSimEnv(EnvConfig):
    """Mobile pick-and-place with robosuite's floating Spot; `task` is a key of `TASKS` (`PickPlace-v0`, ...).

    `measures` holds the thresholds of the closed-loop measures (`--env.measures.drift=0.05`),
    `perturbation` a seeded base or cube perturbation (`--env.perturbation.kind=base
    --env.perturbation.stage=grasp`), and `episode_records` a folder that receives one JSON
    record per episode (put it in the eval's output folder: `progress` reads it from there).
    `object_in_state` puts the cube's position in the base frame into state channels 10-12, as
    the converter's `--object-in-state` does with the recorded `/object` stream: a privileged
    observation, for telling what a policy fails to see from what it fails to do.
    """

    task: str | None = "PickPlace-v0"
    fps: int = POLICY_HZ
    episode_length: int = 300
    observation_height: int = 96
    observation_width: int = 128
    render_mode: str = "rgb_array"
    measures: MeasureOptions = field(default_factory=MeasureOptions)
    perturbation: PerturbationOptions = field(default_factory=PerturbationOptions)
    episode_records: str | None = None
    object_in_state: bool = False
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(DIM,)),
        }
    )
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            **{f"pixels/{camera}": f"{OBS_IMAGES}.{camera}" for camera in CAMERAS},
        }
    )

    def __post_init__(self):
        if self.fps != POLICY_HZ:
            raise ValueError(
                f"--env.fps must be {POLICY_HZ}, the rate the simulator steps the policy at; got {self.fps}."
            )
        for camera in CAMERAS:
            self.features[f"pixels/{camera}"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            )

    @property
    def package_name(self) -> str:
        return "lerobot_decowam.sim.legged.gym_env"

    @property
    def gym_id(self) -> str:
        return f"{NAMESPACE}/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "observation_height": self.observation_height,
            "observation_width": self.observation_width,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
            "measures": asdict(self.measures),
            "perturbation": asdict(self.perturbation),
            "episode_records": self.episode_records,
            "object_in_state": self.object_in_state,
        }


register_envs()
