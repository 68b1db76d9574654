"""`--env.type=armdog_sim`: LeRobot's environment config for the simulated legged manipulator.

Imported at plugin discovery, so it must stay light: it names the gym module and ids as
strings and never imports robosuite. `lerobot-eval` imports `gym_env` (`package_name`) only
when it creates the environment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

DIM = 14  # the project's action and state size (see `interface`; not imported to keep this module light)
CAMERAS = ("head", "wrist")


@EnvConfig.register_subclass("armdog_sim")
@dataclass
class ArmdogSimEnv(EnvConfig):
    """Mobile pick-and-place with robosuite's floating Spot; `task` is `PickPlace-v0` or `PickPlaceShort-v0`."""

    task: str | None = "PickPlace-v0"
    fps: int = 15
    episode_length: int = 300
    observation_height: int = 96
    observation_width: int = 128
    render_mode: str = "rgb_array"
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
        if self.fps != 15:
            raise ValueError(f"--env.fps must be 15, the rate the simulator steps the policy at; got {self.fps}.")
        for camera in CAMERAS:
            self.features[f"pixels/{camera}"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            )

    @property
    def package_name(self) -> str:
        return "lerobot_decowam.sim.legged.gym_env"

    @property
    def gym_id(self) -> str:
        return f"armdog_sim/{self.task}"

    @property
    def gym_kwargs(self) -> dict:
        return {
            "observation_height": self.observation_height,
            "observation_width": self.observation_width,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length,
        }
