"""The simulated legged manipulator: expert recordings through the ARMDOG converter, replay, and `lerobot-eval`.

robosuite runs only in subprocesses: a robosuite render context in the pytest process breaks
later ALOHA renders under EGL.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import av
import h5py
import numpy as np
import pytest

from lerobot_decowam.armdog.convert import ConvertConfig, convert
from lerobot_decowam.armdog.schema import read_episode
from lerobot_decowam.armdog.writer import VideoOptions
from lerobot_decowam.sim.legged import interface
from lerobot_decowam.sim.legged.layout import CUBE_HALF, TABLE_TOP, VARIANTS, sample_layout
from lerobot_decowam.sim.legged.progress import STAGES, stages_reached
from lerobot_decowam.sim.legged.progress import main as progress_main
from lerobot_decowam.sim.legged.trace import main as trace_main

from ..lerobot_cli import ENV, lerobot_eval, lerobot_rollout, lerobot_train
from .scripted import scripted_eval

SEED = 7
EPISODES = 2
SIZE = (64, 80)
FOLDER = "sim_short"
REPO_ID = "local/legged_sim"


def python(*args: str, cwd: Path) -> str:
    """Run `python *args` in a subprocess; fail with the end of stderr; return stdout."""
    result = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, env=ENV, timeout=600)
    assert result.returncode == 0, result.stderr[-4000:]
    return result.stdout


def streams(path: Path) -> dict[str, np.ndarray]:
    """Every dataset of an HDF5 file by path."""
    out: dict[str, np.ndarray] = {}
    with h5py.File(path, "r") as f:
        f.visititems(lambda name, obj: out.__setitem__(name, obj[()]) if isinstance(obj, h5py.Dataset) else None)
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, dict]:
    """Two expert episodes of the short variant, recorded by the CLI: (raw root, its JSON summary)."""
    root = tmp_path_factory.mktemp("legged") / "raw"
    out = python(
        "-m", "lerobot_decowam.sim.legged.record", "--raw-root", str(root), "--episodes", str(EPISODES),
        "--seed", str(SEED), "--camera-size", f"{SIZE[0]}x{SIZE[1]}", "--variant", "short", "--task-folder", FOLDER,
        "--depth", cwd=root.parent,
    )  # fmt: skip
    return root, json.loads(out)


@pytest.fixture(scope="module")
def converted(recorded, tmp_path_factory) -> tuple[Path, object]:
    root, _ = recorded
    output = tmp_path_factory.mktemp("legged_dataset") / "dataset"
    config = ConvertConfig(
        raw_root=root,
        output_root=output,
        repo_id=REPO_ID,
        video=VideoOptions(vcodec="h264", preset="ultrafast"),
        text_encoder="none",
    )
    return output, convert(config)


def test_interface_maps_14d_to_robosuite_order_and_back():
    rng = np.random.default_rng(0)
    for _ in range(100):
        action = np.zeros(interface.DIM)
        action[interface.ARM] = rng.uniform(-2, 2, 6)
        action[interface.GRIPPER] = rng.uniform(0, 1)
        limits = np.array([interface.BASE_SPEED, interface.BASE_SPEED, interface.YAW_RATE])
        action[interface.BASE] = rng.uniform(-1, 1, 3) * limits
        assert np.allclose(interface.from_robosuite(interface.to_robosuite(action)), action)
    action = np.zeros(interface.DIM)
    action[interface.BASE] = (0.5, -0.25, 0.75)  # vx, vy, wz
    action[interface.GRIPPER] = 1.0
    rs = interface.to_robosuite(action)
    assert rs[6:9].tolist() == [-0.25, 0.5, 0.75 / interface.YAW_RATE]  # robosuite: vy, vx, wz
    assert rs[9] == -1.0  # open; +1 closes
    action[10:] = 5.0  # padding is ignored
    assert np.array_equal(interface.to_robosuite(action), rs)
    with pytest.raises(ValueError, match=r"14-D action must have shape \(14,\), got \(10,\)"):
        interface.to_robosuite(np.zeros(10))
    with pytest.raises(ValueError, match=r"robosuite action must have shape \(10,\)"):
        interface.from_robosuite(np.zeros(14))


def test_the_interface_and_its_channel_names_import_neither_lerobot_nor_torch(tmp_path):
    """The env config and the recorder load them at registration and in workers; the converter shares the names."""
    script = (
        "import json, sys; from lerobot_decowam.sim.legged import interface; "
        "print(json.dumps([sorted({'torch', 'lerobot', 'robosuite'} & set(sys.modules)), interface.state_names(True)]))"
    )
    heavy, names = json.loads(python("-c", script, cwd=tmp_path))
    assert heavy == []
    assert names[interface.OBJECT] == ["object_x", "object_y", "object_z"] and names[13] == "pad_3"
    assert names[interface.BASE] == ["base_vx", "base_vy", "base_wz"] and names[interface.GRIPPER] == "gripper"


def test_expert_episodes_pass_the_strict_reader(recorded):
    root, summary = recorded
    assert summary["successes"] == EPISODES
    paths = sorted((root / FOLDER).glob("*.hdf5"))
    assert [p.name for p in paths] == [f"seed_{SEED + i:06d}.hdf5" for i in range(EPISODES)]
    for path in paths:
        episode = read_episode(path)
        try:
            assert episode.attrs["sim"] is True and episode.attrs["success"] is True
            assert episode.attrs["schema_version"] == 1
            assert sorted(episode.cameras) == ["head", "wrist"]
            for camera in episode.cameras.values():
                assert camera.shape == SIZE and camera.encoding == "raw"
                assert np.allclose(np.diff(camera.t), 1 / 15)
                frames = camera.rgb[()]
                assert frames.std() > 10 and not np.array_equal(frames[0], frames[-1])
            head_depth = episode.cameras["head"].depth[()]
            assert head_depth.dtype == np.uint16 and head_depth.shape == (len(episode.cameras["head"].t), *SIZE)
            assert 300 < np.median(head_depth) < 3000  # millimetres: the table and the cube below the mast
            assert not np.array_equal(head_depth[0], head_depth[-1])  # the arm moves through the view
            head, wrist = (episode.cameras[c].rgb[0] for c in ("head", "wrist"))
            assert np.abs(head.astype(int) - wrist).mean() > 10
            arm, command = episode.numeric["arm"], episode.numeric["command"]
            assert np.allclose(np.diff(arm.t), 1 / 30) and arm.t[0] == 0.0
            assert np.array_equal(command.t, arm.t[:-1])  # one clock: a command right after each sample
            opening = episode.numeric["gripper"].data["position"]
            assert opening[0] > 0.95 and opening.min() < 0.7 and opening[-1] > 0.95  # closes on the cube, reopens
            assert np.abs(episode.numeric["base"].data["velocity"][:, :2]).max() > 0.1
            assert set(episode.numeric["base"].data) == {"velocity", "pose"}
        finally:
            episode.close()


def rotation_xyzw(q: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def test_head_camera_calibration_projects_the_cube_onto_its_pixels(recorded):
    """Intrinsics, camera-to-base extrinsics and the base pose put the cube where the head camera sees it."""
    root, _ = recorded
    layout = sample_layout(np.random.default_rng(SEED), VARIANTS["short"])
    cube = np.array([layout.cube[0], layout.cube[1], TABLE_TOP + CUBE_HALF, 1.0])
    episode = read_episode(root / FOLDER / f"seed_{SEED:06d}.hdf5")
    try:
        head = episode.cameras["head"]
        assert episode.cameras["wrist"].extrinsics is None  # it moves with the arm
        pose = episode.numeric["base"].data["pose"][0].astype(np.float64)
        base_to_world = np.eye(4)
        base_to_world[:3, :3] = rotation_xyzw(pose[3:])
        base_to_world[:3, 3] = pose[:3]
        in_camera = np.linalg.inv(base_to_world @ np.array(head.extrinsics)) @ cube
        u, v, _ = np.array(head.intrinsics) @ (in_camera[:3] / in_camera[2])
        column, row = int(u), int(v)
        assert in_camera[2] > 0 and 0 <= row < SIZE[0] and 0 <= column < SIZE[1]
        r, g, b = head.rgb[0][row, column].astype(int)
        assert r > g + 50 and r > b + 50, (r, g, b)  # the red cube
        # Depth is along the optical axis, to the cube's near surface: within a half-diagonal of its centre.
        depth_mm = int(head.depth[0][row, column])
        assert 1000 * in_camera[2] - 1000 * np.sqrt(3) * CUBE_HALF - 5 < depth_mm < 1000 * in_camera[2] + 5
    finally:
        episode.close()


def test_the_cube_is_recorded_as_a_tracked_object_that_the_env_can_put_in_the_state(recorded, converted, tmp_path):
    """`/object/position` is the cube in the base frame; `--env.object_in_state` gives the policy the same numbers."""
    root, _ = recorded
    raw = streams(root / FOLDER / f"seed_{SEED:06d}.hdf5")
    assert np.array_equal(raw["object/t"], raw["base/t"])
    layout = sample_layout(np.random.default_rng(SEED), VARIANTS["short"])
    x, y, z, _, _, qz, qw = raw["base/pose"][0].astype(np.float64)
    yaw = 2 * np.arctan2(qz, qw)
    ahead, left, up = raw["object/position"][0]
    world = [x + np.cos(yaw) * ahead - np.sin(yaw) * left, y + np.sin(yaw) * ahead + np.cos(yaw) * left, z + up]
    assert np.allclose(world, [layout.cube[0], layout.cube[1], TABLE_TOP + CUBE_HALF], atol=3e-3)
    # The base drives up to the cube (it docks about 0.85 m from it, within the arm's reach).
    distance = np.linalg.norm(raw["object/position"][:, :2], axis=1)
    assert distance.min() < distance[0] - 0.15
    output, _ = converted
    features = json.loads((output / "meta" / "info.json").read_text())["features"]
    assert features["observation.object.position"]["names"] == ["x", "y", "z"]

    script = f"""
import json, gymnasium as gym
from lerobot_decowam.sim.legged.env_config import ArmdogSimEnv
states = {{}}
for flag in (False, True):
    config = ArmdogSimEnv(task="PickPlaceShort-v0", observation_height={SIZE[0]}, observation_width={SIZE[1]},
                          object_in_state=flag)
    env = gym.make(config.gym_id, **config.gym_kwargs)
    states[str(flag)] = env.reset(seed={SEED})[0]["agent_pos"].tolist()
    env.close()
print(json.dumps(states))
"""
    states = {flag: np.array(state) for flag, state in json.loads(python("-c", script, cwd=tmp_path)).items()}
    plain, privileged = states["False"], states["True"]
    assert not plain[10:].any() and privileged[13] == 0
    assert np.allclose(privileged[10:13], raw["object/position"][0], atol=1e-4)
    assert np.array_equal(privileged[:10], plain[:10])


def test_the_expert_passes_every_stage_in_order(recorded):
    _, summary = recorded
    for episode in summary["episodes"]:
        stages = episode["stages"]
        assert list(stages) == list(STAGES)
        steps = [stages[s] for s in STAGES]
        # Approach comes well after the start (the base drives to the table first), success before the end.
        assert 0 < steps[0] < steps[1] < steps[2] < steps[3] <= steps[4] < episode["steps"]


def test_episodes_convert_to_a_14d_lerobot_dataset(recorded, converted):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = recorded
    output, result = converted
    assert (result.converted, result.quarantined) == (EPISODES, 0)
    dataset = LeRobotDataset(REPO_ID, root=output, video_backend="pyav")
    features = dataset.meta.features
    for camera in ("head", "wrist"):
        assert tuple(features[f"observation.images.{camera}"]["shape"]) == (*SIZE, 3)
    assert tuple(features["observation.state"]["shape"]) == tuple(features["action"]["shape"]) == (14,)
    assert features["action"]["names"] == interface.NAMES
    assert dataset.fps == 15 and dataset.num_episodes == EPISODES
    table = dataset.hf_dataset.with_format("numpy")[:]
    episode = table["episode_index"] == 0
    state, action = table["observation.state"][episode], table["action"][episode]
    assert not state[:, 10:].any() and not action[:, 10:].any()

    # The dataset's action at frame k is the raw command at t = k / 15: every second 30 Hz command.
    raw = streams(root / FOLDER / f"seed_{SEED:06d}.hdf5")
    commanded = np.concatenate([raw["command/arm"], raw["command/gripper"][:, None], raw["command/base_velocity"]], 1)
    assert np.allclose(action[:, :10], commanded[::2][: len(action)])
    # The measured base velocity follows the command in the same units (m/s, rad/s).
    moving = np.abs(action[:, 7:9]).max(1) > 0.1
    assert moving.sum() > 10
    assert np.abs(state[moving, 7:9]).max() > 0.1
    assert np.abs(state[:, 7:10] - action[:, 7:10]).mean(0).max() < 0.03


def test_recorded_depth_converts_when_asked(recorded, tmp_path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    root, _ = recorded
    config = ConvertConfig(
        raw_root=root,
        output_root=tmp_path / "with_depth",
        repo_id=REPO_ID,
        depth=True,
        video=VideoOptions(vcodec="h264", preset="ultrafast"),
        text_encoder="none",
    )
    assert convert(config).quarantined == 0
    dataset = LeRobotDataset(REPO_ID, root=config.output_root, video_backend="pyav")
    for camera in ("head", "wrist"):
        assert tuple(dataset.meta.features[f"observation.images.{camera}_depth"]["shape"]) == (*SIZE, 1)
    assert tuple(dataset[0]["observation.images.head_depth"].shape) == (1, *SIZE)


def test_replaying_the_commands_from_the_seed_reproduces_the_episode(recorded, tmp_path):
    root, _ = recorded
    source = root / FOLDER / f"seed_{SEED:06d}.hdf5"
    original = streams(source)
    replay = ["-m", "lerobot_decowam.sim.legged.replay", "--raw-file", str(source), "--seed", str(SEED)]
    out = json.loads(python(*replay, "--variant", "short", "--out", str(tmp_path / "full.hdf5"), cwd=tmp_path))
    assert out["success"] is True
    full = streams(tmp_path / "full.hdf5")
    assert sorted(full) == sorted(original)
    for key in original:
        assert np.array_equal(full[key], original[key]), key

    # Stopped while the cube is still being carried, the same commands do not succeed.
    steps = 150
    part_file = tmp_path / "part.hdf5"
    out = python(*replay, "--variant", "short", "--out", str(part_file), "--steps", str(steps), cwd=tmp_path)
    assert json.loads(out)["success"] is False
    part = streams(part_file)
    assert np.array_equal(part["command/arm"], original["command/arm"][:steps])
    assert np.array_equal(part["arm/qpos"], original["arm/qpos"][: steps + 1])
    with h5py.File(part_file, "r") as f:
        assert not f.attrs["success"]


def test_gym_env_renders_after_another_simulation_is_freed_and_tracks_base_commands(tmp_path):
    script = """
import gc, json, numpy as np
from lerobot_decowam.sim.legged.gym_env import LeggedPickPlaceEnv
keep = LeggedPickPlaceEnv("short", 64, 80)
before = keep.reset(seed=3)[0]["pixels"]
other = LeggedPickPlaceEnv("short", 64, 80)
other.reset(seed=4)
other.close(); del other; gc.collect()
obs = keep.reset(seed=3)[0]
same = {c: bool(np.array_equal(before[c], obs["pixels"][c])) and float(before[c].std()) > 10 for c in before}
action = obs["agent_pos"].astype(np.float64)
action[7:10] = (0.3, -0.2, 0.6)  # vx m/s, vy m/s, wz rad/s in the body frame
for _ in range(8):
    obs, reward, terminated, truncated, info = keep.step(action)
print(json.dumps({"same": same, "velocity": obs["agent_pos"][7:10].tolist(), "shape": list(obs["agent_pos"].shape),
                  "reward": reward, "info": info, "done": terminated or truncated}))
"""
    out = json.loads(python("-c", script, cwd=tmp_path))
    assert out["same"] == {"head": True, "wrist": True}
    assert out["shape"] == [14]
    assert np.allclose(out["velocity"], [0.3, -0.2, 0.6], atol=0.03)
    # Driving away from the table is no progress.
    assert out["reward"] == 0.0 and out["info"] == {"is_success": False, "stages_reached": 0} and not out["done"]


@pytest.fixture(scope="module")
def trained(converted, tmp_path_factory) -> tuple[Path, str]:
    """A tiny DECOWAM trained two steps on the sim demonstrations: (checkpoint, training log)."""
    dataset, _ = converted
    return lerobot_train(dataset, REPO_ID, tmp_path_factory.mktemp("legged_train") / "train")


def test_a_trace_follows_one_closed_loop_episode_step_by_step(trained, tmp_path, capsys):
    checkpoint, _ = trained
    out = tmp_path / "trace.json"
    env = ["--env.task=PickPlaceShort-v0", "--env.episode_length=4",
           f"--env.observation_height={SIZE[0]}", f"--env.observation_width={SIZE[1]}"]  # fmt: skip
    assert trace_main(["--checkpoint", str(checkpoint), "--seed", "7", "--output", str(out), "--every", "1", *env]) == 0
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 4  # one per policy step, none from the env's reset after the last
    assert [row["t"] for row in rows] == pytest.approx([i / 15 for i in range(4)], abs=1e-6)
    assert all(len(row["command"]) == 14 for row in rows)
    first = rows[0]
    # At the reset the gripper is open, away from the cube and above it, and no stage holds.
    assert first["opening"] > 0.9 and not first["touching"] and first["stages"] == []
    assert first["tcp_from_cube"][0] < -0.2 and first["tcp_from_cube"][2] > 0.3
    printed = capsys.readouterr().out
    assert len([line for line in printed.splitlines() if " | " in line]) == 1 + 4  # the header, a row per step
    assert trace_main(["--checkpoint", str(tmp_path), "--seed", "7", "--output", str(out)]) == 2
    assert "has no config.json" in capsys.readouterr().err


def test_checkpoint_trained_on_sim_demonstrations_runs_in_lerobot_eval(trained, tmp_path):
    checkpoint, log = trained
    assert "loss_action" in log
    # Two episodes at once: LeRobot's asynchronous vector env, whose worker processes only unpickle the config.
    lerobot_eval(
        checkpoint, tmp_path / "eval", "--env.type=armdog_sim", "--env.task=PickPlaceShort-v0",
        "--env.episode_length=6", f"--env.observation_height={SIZE[0]}", f"--env.observation_width={SIZE[1]}",
        "--policy.save_predicted_video=true", episodes=2, batch_size=2,
    )  # fmt: skip
    info = json.loads((tmp_path / "eval" / "eval_info.json").read_text())
    overall, metrics = info["overall"], info["per_task"][0]["metrics"]
    assert overall["n_episodes"] == 2
    # Six policy steps are 0.4 s: far too short to carry and place the cube (the expert needs about 10 s).
    assert overall["pc_success"] == 0.0 and metrics["successes"] == [False, False]
    assert all(0.0 <= r < 1.0 for r in metrics["max_rewards"])  # a reward of 1 is success
    assert len(stages_reached(info)) == 2  # every reward is a whole number of stages
    progress = [
        "-m", "lerobot_decowam.sim.legged.progress", "--eval", f"tiny={tmp_path / 'eval' / 'eval_info.json'}",
        "--output", str(tmp_path / "progress"),
    ]  # fmt: skip
    assert "| tiny | 2 |" in python(*progress, cwd=tmp_path)
    rates = json.loads((tmp_path / "progress" / "stage_progress.json").read_text())["rates"]["tiny"]
    assert rates["success"] == overall["pc_success"] and list(rates) == list(STAGES)
    assert len(overall["video_paths"]) == 2 and all((tmp_path / p).stat().st_size > 0 for p in overall["video_paths"])
    # The imagined future: one chunk of 48 steps for both environments side by side, at the model's 64x64.
    (predicted,) = overall["predicted_video_paths"]
    with av.open(str(tmp_path / predicted)) as container:
        frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    assert len(frames) == 48 and frames[0].shape == (64, 128, 3)


def test_lerobot_rollout_drives_the_simulated_robot_with_real_time_chunking(trained, tmp_path):
    checkpoint, _ = trained
    records = tmp_path / "records"
    # Half speed (7.5 commands per wall-clock second) so a slow computer keeps up; the policy's 15 Hz holds
    # in simulated time.
    log = lerobot_rollout(
        checkpoint, tmp_path, "--robot.type=armdog_sim", "--robot.task=PickPlaceShort-v0", "--robot.seed=11",
        f"--robot.observation_height={SIZE[0]}", f"--robot.observation_width={SIZE[1]}", "--robot.time_scale=0.5",
        f"--robot.episode_records={records}", "--fps=7.5", "--duration=4", "--inference.type=rtc",
        "--inference.rtc.execution_horizon=8", f"--task={interface.INSTRUCTION}",
    )  # fmt: skip
    assert "RTC inference thread started" in log and "RTC inference error" not in log
    # DECOWAM's queue rule: each chunk skips the actions executed meanwhile, which LeRobot's rounded-up
    # latency would disagree with (and warn about) at most boundaries.
    assert "skips the actions the robot executed" in log and "Indexes diff is not equal" not in log
    record = json.loads((records / "seed_000011.json").read_text())
    assert record["variant"] == "short" and record["time_scale"] == 0.5 and record["simulated_s"] > 0
    commands = np.array(record["commands"])
    # The robot executed the policy's chunks, not its initial hold: several commands, and ones that differ.
    assert len(commands) >= 2 and np.abs(np.diff(commands[:, 1:], axis=0)).max() > 0
    assert record["command_channels"][7:10] == ["base_vx.vel", "base_vy.vel", "base_wz.vel"]


# The expert's commands, each held for one 15 Hz policy step (two control steps), as `lerobot-eval` steps the
# env; the expert itself still sees every control step. Prints the policy-rate commands, whether the episode
# succeeded, and the env's reward at every policy step up to its first success.
HELD_EXPERT = """
import json, sys
import numpy as np
from lerobot_decowam.sim.legged import interface
from lerobot_decowam.sim.legged.expert import Expert
from lerobot_decowam.sim.legged.measures import EpisodeMonitor, MeasureOptions
from lerobot_decowam.sim.legged.progress import StageTracker
from lerobot_decowam.sim.legged.rollout import record_rollout
from lerobot_decowam.sim.legged.task import CONTROL_HZ, LeggedPickPlace

class Conditions(EpisodeMonitor):
    def reset(self):
        super().reset()
        self.history = []
    def update(self, conditions, *state):
        self.history.append([bool(c) for c in conditions])
        return super().update(conditions, *state)

def held(commands):
    for command in commands:
        yield command
        if next(commands, None) is None:
            return
        yield command

task = LeggedPickPlace("short", camera_size=None)
conditions = Conditions(MeasureOptions(), CONTROL_HZ)
log, success = record_rollout(task, int(sys.argv[1]), held(Expert(task).commands()), monitor=conditions)
task.close()
commands = np.zeros((len(log.samples["command"]["t"]), interface.DIM), np.float32)
commands[:, interface.ARM] = log.array("command", "arm")
commands[:, interface.GRIPPER] = log.array("command", "gripper")
commands[:, interface.BASE] = log.array("command", "base_velocity")
policy_rate = commands[::2]
assert np.array_equal(commands[1::2], policy_rate[: len(commands[1::2])])
progress, rewards = StageTracker(), []
progress.update(conditions.history[0])
for step in range((len(conditions.history) - 1) // 2):
    progress.update(conditions.history[2 * step + 1])
    progress.update(conditions.history[2 * step + 2])
    rewards.append(progress.fraction)
    if conditions.history[2 * step + 2][-1]:
        break
print(json.dumps({"commands": policy_rate.tolist(), "success": success, "rewards": rewards,
                  "first_steps": conditions.stages.first_step}))
"""


def test_lerobot_eval_reproduces_the_expert_and_a_held_action_reaches_no_stage(tmp_path):
    """The env is deterministic per seed, so the expert's commands played by a policy succeed in `lerobot-eval`
    at the step and with the rewards the expert saw; a policy holding its first state reaches no stage."""
    seed = 11
    expert = json.loads(python("-c", HELD_EXPERT, str(seed), cwd=tmp_path))
    assert expert["success"] and expert["rewards"][-1] == 1.0
    steps = len(expert["rewards"])
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps([expert["commands"], "hold"]))
    env = ["--env.type=armdog_sim", "--env.task=PickPlaceShort-v0", f"--env.episode_length={steps + 10}",
           "--env.observation_height=16", "--env.observation_width=16", f"--seed={seed}"]  # fmt: skip
    info = scripted_eval(
        tmp_path / "eval", *env, f"--env.episode_records={tmp_path / 'eval' / 'episodes'}", plan=plan, episodes=2
    )
    metrics = info["per_task"][0]["metrics"]
    # Episode 0 (seed 11) replays the expert: it ends at the expert's first success, not 10 steps later.
    assert metrics["successes"] == [True, False]
    assert metrics["max_rewards"][0] == 1.0
    assert metrics["sum_rewards"][0] == pytest.approx(sum(expert["rewards"]))
    # Episode 1 (seed 12) holds still for the whole episode.
    assert metrics["max_rewards"][1] == 0.0 and metrics["sum_rewards"][1] == 0.0
    assert stages_reached(info) == [len(STAGES), 0]
    assert info["overall"]["pc_success"] == 50.0
    # The env's records: stage and completion times on the control clock, as the expert reached them.
    replayed, held = (json.loads((tmp_path / "eval" / "episodes" / f"seed_{s:06d}.json").read_text()) for s in (11, 12))
    assert replayed["success"] and replayed["docked"] and replayed["coordinated"]
    assert list(replayed["stage_times_s"].values()) == pytest.approx([step / 30 for step in expert["first_steps"]])
    assert replayed["completion_time_s"] == pytest.approx(expert["first_steps"][-1] / 30)
    assert not held["success"] and not held["docked"] and held["completion_time_s"] is None
    assert replayed["perturbation"]["kind"] == "none" and replayed["perturbation"]["applied_at_s"] is None

    # The same commands after a seeded push of the base 0.2 s in: played blind, they no longer dock.
    pushed = scripted_eval(
        tmp_path / "pushed", *env, f"--env.episode_records={tmp_path / 'pushed' / 'episodes'}",
        "--env.perturbation.kind=base", "--env.perturbation.stage=start", "--env.perturbation.delay_s=0.2",
        "--env.perturbation.distance=0.3", "--env.perturbation.yaw=0.4", plan=plan, episodes=1,
    )  # fmt: skip
    assert pushed["per_task"][0]["metrics"]["successes"] == [False]
    record = json.loads((tmp_path / "pushed" / "episodes" / f"seed_{seed:06d}.json").read_text())
    assert record["perturbation"]["applied_at_s"] == pytest.approx(0.2)
    assert np.linalg.norm(record["perturbation"]["base_displacement"][:2]) == pytest.approx(0.3)

    # Table VII from both: the expert's replay succeeds and docks unperturbed, fails pushed.
    out = tmp_path / "tables"
    evals = [f"expert={tmp_path / folder / 'eval_info.json'}" for folder in ("eval", "pushed")]
    assert progress_main(["--eval", evals[0], "--eval", evals[1], "--output", str(out)]) == 0
    tables = json.loads((out / "measures.json").read_text())
    assert tables["table_vii_a"]["expert"] == {
        "success": 50.0,
        "completion_time_s": pytest.approx(replayed["completion_time_s"]),
    }
    assert tables["table_vii_b"]["expert"] == {"BD-SR": 50.0, "WBCM-SR": 50.0, "BDP-SR": 0.0, "AR-SR": None}
