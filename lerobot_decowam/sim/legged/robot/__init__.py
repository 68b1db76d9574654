"""`--robot.type=armdog_sim`: the simulated legged manipulator as a LeRobot robot, for `lerobot-rollout`.

`config_armdog_sim` (imported at plugin discovery; no simulator) registers the config, and
`armdog_sim` holds the robot, which LeRobot's `make_robot_from_config` finds by that name.
"""
