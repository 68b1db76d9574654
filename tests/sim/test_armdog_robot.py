"""`--robot.type=armdog_sim`: the simulated legged manipulator behind LeRobot's `Robot` interface.

robosuite runs only in subprocesses (see `test_legged.py`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from lerobot.robots.utils import make_robot_from_config

import lerobot_policy_decowam  # noqa: F401  (registers the robot type, as plugin discovery does)
from lerobot_decowam.sim.legged.errors import SimOptionError
from lerobot_decowam.sim.legged.robot.armdog_sim import FEATURES
from lerobot_decowam.sim.legged.robot.config_armdog_sim import ArmdogSimConfig

from ..lerobot_cli import ENV


def python(script: str, cwd: Path) -> dict:
    """Run `script` in a fresh interpreter; its last line of output is JSON."""
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=600
    )
    assert result.returncode == 0, result.stderr[-4000:]
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_features_are_the_datasets_channels_with_lerobots_suffixes():
    from lerobot_decowam.sim.legged.interface import NAMES

    # `lerobot-rollout` routes only `.pos` and `.vel` scalars to the policy: every channel must carry one.
    assert [name.rsplit(".", 1)[0] for name in FEATURES] == NAMES
    assert [name for name in FEATURES if name.endswith(".vel")] == ["base_vx.vel", "base_vy.vel", "base_wz.vel"]
    robot = make_robot_from_config(ArmdogSimConfig(observation_height=48, observation_width=64))
    assert type(robot).__name__ == "ArmdogSim" and not robot.is_connected
    assert list(robot.action_features) == FEATURES
    assert robot.observation_features["head"] == (48, 64, 3) and robot.observation_features["wrist"] == (48, 64, 3)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"task": "Walk-v0"}, "--robot.task must be one of"),
        ({"time_scale": 0.0}, "--robot.time_scale must be positive"),
    ],
)
def test_a_mistaken_option_is_one_sentence(options, message):
    with pytest.raises(SimOptionError, match=message):
        ArmdogSimConfig(**options)


STEPPED = """
import json, numpy as np
from lerobot_decowam.sim.legged.gym_env import LeggedPickPlaceEnv
from lerobot_decowam.sim.legged.robot.armdog_sim import ArmdogSim, FEATURES
from lerobot_decowam.sim.legged.robot.config_armdog_sim import ArmdogSimConfig

robot = ArmdogSim(ArmdogSimConfig(task="PickPlaceShort-v0", seed=3, observation_height=48, observation_width=64,
                                  real_time=False, episode_records="records"))
robot.connect()
first = robot.get_observation()
env = LeggedPickPlaceEnv("short", 48, 64)
obs, _ = env.reset(seed=3)
command = {name: first[name] for name in FEATURES}
command.update({"base_vx.vel": 0.3, "base_vy.vel": -0.2, "base_wz.vel": 0.6, "gripper.pos": 0.5})
for _ in range(6):
    robot.send_action(command)
    obs, *_ = env.step(np.array([command[name] for name in FEATURES]))
seen = robot.get_observation()
# A partial command changes only what it names: the base stops, the arm holds.
sent = robot.send_action({"base_vx.vel": 0.0, "base_vy.vel": 0.0, "base_wz.vel": 0.0})
robot.disconnect()
record = json.load(open("records/seed_000003.json"))
print(json.dumps({
    "state": [seen[name] for name in FEATURES], "env_state": obs["agent_pos"].tolist(),
    "images": {c: bool(np.array_equal(seen[c], obs["pixels"][c])) and float(seen[c].std()) > 10 for c in obs["pixels"]},
    "sent": sent, "last": record["commands"][-1], "first_arm": [first[n] for n in FEATURES[:6]],
    "simulated_s": record["simulated_s"], "n_commands": len(record["commands"]), "variant": record["variant"],
}))
"""


def test_stepped_robot_matches_the_env_and_partial_commands_keep_the_other_channels(tmp_path):
    out = python(STEPPED, tmp_path)
    # Without real time each command is one 15 Hz policy step of `lerobot-eval`'s env: same states, same images.
    assert out["state"] == pytest.approx(out["env_state"], abs=1e-6)
    assert out["images"] == {"head": True, "wrist": True}
    assert out["state"][7:10] == pytest.approx([0.3, -0.2, 0.6], abs=0.05)
    assert out["sent"] == {"base_vx.vel": 0.0, "base_vy.vel": 0.0, "base_wz.vel": 0.0}
    time_s, *last = out["last"]
    assert time_s == pytest.approx(6 / 15) and last[7:10] == [0.0, 0.0, 0.0]
    assert last[6] == 0.5 and last[:6] == pytest.approx(out["first_arm"])
    assert out["n_commands"] == 7 and out["simulated_s"] == pytest.approx(7 / 15) and out["variant"] == "short"


OBJECT_IN_STATE = """
import json
from lerobot_decowam.sim.legged.gym_env import LeggedPickPlaceEnv
from lerobot_decowam.sim.legged.robot.armdog_sim import ArmdogSim
from lerobot_decowam.sim.legged.robot.config_armdog_sim import ArmdogSimConfig

robot = ArmdogSim(ArmdogSimConfig(task="PickPlaceShort-v0", seed=5, observation_height=48, observation_width=64,
                                  real_time=False, object_in_state=True))
robot.connect()
robot.send_action({"base_vx.vel": 0.3, "base_wz.vel": 0.5})
seen = robot.get_observation()
robot.disconnect()
env = LeggedPickPlaceEnv("short", 48, 64, object_in_state=True)
env.reset(seed=5)
obs, *_ = env.step([*env.sim_task.state()[:7], 0.3, 0.0, 0.5, 0, 0, 0, 0])
names = list(robot.observation_features)
print(json.dumps({"names": names, "state": [seen[n] for n in names[:14]], "env_state": obs["agent_pos"].tolist(),
                  "commands": list(robot.action_features)}))
"""


def test_with_the_cube_in_the_state_the_robot_names_and_fills_the_channels_as_the_env_does(tmp_path):
    out = python(OBJECT_IN_STATE, tmp_path)
    from lerobot_decowam.armdog.writer import state_names

    # The converter's `--object-in-state` names: a policy trained on that data reads the same channels.
    assert [name.rsplit(".", 1)[0] for name in out["names"][:14]] == state_names(object_in_state=True)
    assert out["commands"] == FEATURES  # the command keeps its padding
    assert out["state"] == pytest.approx(out["env_state"], abs=1e-6)
    assert out["state"][10:13] != pytest.approx([0.0, 0.0, 0.0], abs=0.05)  # the cube, about 1 m ahead


REAL_TIME = """
import json, time
from lerobot_decowam.sim.legged.robot.armdog_sim import ArmdogSim, FEATURES
from lerobot_decowam.sim.legged.robot.config_armdog_sim import ArmdogSimConfig

robot = ArmdogSim(ArmdogSimConfig(task="PickPlaceShort-v0", seed=3, observation_height=48, observation_width=64,
                                  time_scale=0.5))
robot.connect()
robot.send_action({"base_vx.vel": 0.3})
time.sleep(1.0)  # nobody calls the robot for a second: it keeps driving
seen = robot.get_observation()
print(json.dumps({"simulated_s": robot.episode_record()["simulated_s"], "vx": seen["base_vx.vel"]}))
robot.disconnect()
"""


def test_in_real_time_the_simulation_follows_the_clock_holding_the_last_command(tmp_path):
    out = python(REAL_TIME, tmp_path)
    # One wall-clock second at time_scale 0.5 is at least half a simulated second (30 Hz control steps).
    assert out["simulated_s"] >= 0.5 - 1 / 30
    assert out["vx"] == pytest.approx(0.3, abs=0.05)


def test_an_unknown_command_channel_is_one_sentence_and_a_robot_acts_only_when_connected():
    robot = make_robot_from_config(ArmdogSimConfig(observation_height=48, observation_width=64))
    with pytest.raises(ValueError, match=r"^armdog_sim has no action channels \['shoulder.pos'\]; its channels are"):
        robot.send_action({"shoulder.pos": 0.1})
    with pytest.raises(RuntimeError, match=r"is not connected; call `connect\(\)` first"):
        robot.send_action({"arm_0.pos": 0.1})
    with pytest.raises(RuntimeError, match="is not connected"):
        robot.get_observation()
