"""A simulated legged mobile manipulator (robosuite `SpotWithArmFloating`) for DECOWAM.

`record` writes expert demonstrations as raw ARMDOG episodes (schema version 1) for the
project's converter, `replay` re-simulates an episode's commands, `gym_env` is the gymnasium
environment `lerobot-eval` runs a checkpoint in, and `env_config` registers it as
`--env.type=armdog_sim`. Modules: `task` (the robosuite task), `layout` (seeded initial
conditions), `rendering` (EGL-safe offscreen contexts), `interface` (14-D <-> robosuite
10-D), `ik` and `expert` (the privileged demonstrator), `rollout` (one logged episode),
`raw_recorder` (the HDF5 writer). `env_config`, `interface`, `layout` and `raw_recorder`
do not import robosuite.
"""
