"""Entry point for LeRobot's plugin discovery, which imports this exact module name."""

import lerobot_decowam.configuration_decowam  # noqa: F401  (registers the `decowam` policy type)
import lerobot_decowam.sim.legged.env_config  # noqa: F401  (registers `--env.type=armdog_sim`; imports no simulator)
import lerobot_decowam.sim.legged.robot.config_armdog_sim  # noqa: F401  (registers `--robot.type=armdog_sim`)
