"""Scripted bimanual ALOHA expert for `transfer_cube` and `insertion`, replayed in gym_aloha's joint env.

Script (the classic ALOHA recipe): the waypoint schedules of `aloha_waypoints` drive the mocap
targets of gym_aloha's end-effector task, seeded with the object poses `AlohaEnv.reset(seed)` draws;
the arm joints it reaches, plus the commanded grippers, form a (400, 14) joint-position action
sequence. That sequence is replayed from the same seed in gym_aloha's joint-controlled task (the
one `gym.make("gym_aloha/Aloha...-v0")` and `--env.type=aloha` run), and an episode counts only if
the replay reaches the task's maximum reward. Replays render only when recording, and then only
the `top` camera, which is the one the aloha dataset features keep.

Record N demonstrations (video of the kept replays):
    python -m lerobot_decowam.sim.aloha_expert --task transfer_cube --episodes 50 --root DIR
Measure the replay success over seeds 0..49 without recording:
    python -m lerobot_decowam.sim.aloha_expert --task insertion --episodes 50 --measure
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dm_control import mujoco
from dm_control.rl import control
from gym_aloha.constants import ASSETS_DIR, DT, normalize_puppet_gripper_position
from gym_aloha.tasks import sim, sim_end_effector
from gym_aloha.utils import sample_box_pose, sample_insertion_pose

from . import aloha_waypoints as waypoints
from .aloha import record_expert_dataset

MAX_REWARD = 4  # both gym_aloha tasks: the cube held by the left gripper off the table / the peg on the pin
WELD_TORQUE_SCALE = 20.0  # mocap welds' rotational stiffness relative to the translational one (eq_data[10])
# Under mujoco 3 the stock scale (1) lets the grippers' orientation lag the mocap targets; 20 reproduces
# the joint trajectories of mujoco 2.3.3, for which the waypoints were written, to about 1e-4 rad.
CAMERA, HEIGHT, WIDTH = "top", 480, 640  # the `observation.images.top` camera and its size (px)
OBJECTS = slice(16, None)  # qpos of the free objects (cube; or peg then socket), after the two arms' 16
LEFT_GRIPPER_CTRL, RIGHT_GRIPPER_CTRL = 0, 2  # actuators of each arm's first finger

ENV_TASKS = {  # task -> (joint-controlled model, its task, end-effector model, its task)
    "transfer_cube": (
        "bimanual_viperx_transfer_cube.xml",
        sim.TransferCubeTask,
        "bimanual_viperx_end_effector_transfer_cube.xml",
        sim_end_effector.TransferCubeEndEffectorTask,
    ),
    "insertion": (
        "bimanual_viperx_insertion.xml",
        sim.InsertionTask,
        "bimanual_viperx_end_effector_insertion.xml",
        sim_end_effector.InsertionEndEffectorTask,
    ),
}


@dataclass(frozen=True)
class ExpertEpisode:
    """One scripted demonstration: `actions` (T, 14) joint-position commands in gym_aloha's action layout."""

    task: str
    seed: int
    actions: np.ndarray
    ee_max_reward: float  # in the end-effector rollout, for diagnostics
    replay_max_reward: float  # in the joint replay: the criterion

    @property
    def success(self) -> bool:
        return self.replay_max_reward == MAX_REWARD


def object_poses(task: str, seed: int) -> np.ndarray:
    """(7,) cube or (14,) peg and socket free-joint poses for `seed`, drawn as `AlohaEnv.reset(seed=seed)` does."""
    if task == "transfer_cube":
        return sample_box_pose(seed)
    return np.concatenate(sample_insertion_pose(seed))


def _observe(task, physics, cameras: Sequence[str]) -> dict:
    """Joint state and gripper controls, rendering only `cameras` (gym_aloha's tasks render three per step)."""
    return {
        "qpos": task.get_qpos(physics),
        "gripper_ctrl": physics.data.ctrl.copy(),
        "images": {name: physics.render(height=HEIGHT, width=WIDTH, camera_id=name) for name in cameras},
    }


def _environment(xml: str, task) -> control.Environment:
    physics = mujoco.Physics.from_xml_path(str(ASSETS_DIR / xml))
    return control.Environment(
        physics, task, time_limit=float("inf"), control_timestep=DT, n_sub_steps=None, flat_observation=False
    )


def ee_environment(task: str, seed: int) -> control.Environment:
    """gym_aloha's mocap end-effector env for `task`, objects placed from `seed`, welds stiffened, no rendering."""
    _, _, xml, base = ENV_TASKS[task]

    class Seeded(base):
        def initialize_episode(self, physics):
            super().initialize_episode(physics)  # places the objects unseeded, then they are overwritten
            physics.data.qpos[OBJECTS] = object_poses(task, seed)

        def get_observation(self, physics):
            return _observe(self, physics, ())

    env = _environment(xml, Seeded())
    env.physics.model.eq_data[:, 10] = WELD_TORQUE_SCALE
    return env


def joint_environment(task: str, cameras: Sequence[str] = ()) -> control.Environment:
    """gym_aloha's joint-controlled env for `task` (as `AlohaEnv` builds it), rendering `env.task.cameras`."""
    xml, base, _, _ = ENV_TASKS[task]

    class Observed(base):
        def get_observation(self, physics):
            return _observe(self, physics, self.cameras)

    observed = Observed()
    observed.cameras = tuple(cameras)
    return _environment(xml, observed)


def ee_rollout(task: str, seed: int) -> tuple[np.ndarray, float]:
    """Run the waypoint script in the end-effector env: (EPISODE_STEPS, 14) joint actions and the max reward.

    Action t is the arm joints and normalized gripper commands observed before end-effector step t,
    the layout of gym_aloha's joint actions (per arm 6 joints then the gripper, 0 closed, 1 open).
    """
    env = ee_environment(task, seed)
    timestep = env.reset()
    data = env.physics.data
    objects = data.qpos[OBJECTS].copy()
    left, right = (waypoints.Waypoint(0, data.mocap_pos[i].copy(), data.mocap_quat[i].copy(), 0.0) for i in (0, 1))
    if task == "transfer_cube":
        plans = waypoints.transfer_cube(objects[:3], left, right)
    else:
        plans = waypoints.insertion(objects[:3], objects[7:10], left, right)
    commands = np.concatenate([waypoints.interpolate(plan) for plan in plans], axis=1)  # (T, 16)
    actions, rewards = [], []
    for command in commands:
        qpos, ctrl = timestep.observation["qpos"].copy(), timestep.observation["gripper_ctrl"]
        qpos[6] = normalize_puppet_gripper_position(ctrl[LEFT_GRIPPER_CTRL])
        qpos[13] = normalize_puppet_gripper_position(ctrl[RIGHT_GRIPPER_CTRL])
        actions.append(qpos)
        timestep = env.step(command)
        rewards.append(timestep.reward)
    return np.stack(actions), float(max(rewards))


def replay(
    task: str, seed: int, actions: np.ndarray, cameras: Sequence[str] = (), render_steps: int | None = None
) -> Iterator[tuple[dict, float]]:
    """Replay (T, 14) `actions` in the joint env reset to `seed`; yield (observation before step t, reward after it).

    Observations hold `qpos` (14,) in `observation.state`'s layout and, for the first `render_steps`
    of them (default all T), the images of `cameras`.
    """
    render_steps = len(actions) if render_steps is None else render_steps
    env = joint_environment(task, cameras if render_steps > 0 else ())
    sim.BOX_POSE[0] = object_poses(task, seed)  # read by the task's reset, as in `AlohaEnv.reset`
    timestep = env.reset()
    for t, action in enumerate(actions):
        observation = timestep.observation
        if t + 1 >= render_steps:
            env.task.cameras = ()
        timestep = env.step(action)
        yield observation, float(timestep.reward)


def expert_episode(task: str, seed: int) -> ExpertEpisode:
    """Script one `task` episode from `seed` and judge it by its joint replay (no rendering, about 0.5 s)."""
    if task not in ENV_TASKS:
        raise ValueError(f"unknown ALOHA task {task!r}; expected one of {sorted(ENV_TASKS)}")
    actions, ee_reward = ee_rollout(task, seed)
    replay_reward = max(reward for _, reward in replay(task, seed, actions))
    return ExpertEpisode(task, seed, actions, ee_reward, replay_reward)


def expert_success_rate(task: str, seeds: Sequence[int]) -> float:
    """Fraction of `seeds` whose expert joint replay reaches the maximum reward."""
    return float(np.mean([expert_episode(task, seed).success for seed in seeds]))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", choices=sorted(ENV_TASKS), default="transfer_cube")
    parser.add_argument("--episodes", type=int, default=50, help="episodes to record (or seeds to measure)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--root", type=Path, help="dataset directory (must not exist yet)")
    parser.add_argument("--repo-id", default=None, help="default: local/aloha_expert_<task>")
    parser.add_argument("--max-attempts", type=int, default=None, help="seeds to try at most (default 2x episodes)")
    parser.add_argument("--frames", type=int, default=None, help="write only each episode's first N frames")
    parser.add_argument("--measure", action="store_true", help="only report replay success, record nothing")
    args = parser.parse_args(argv)
    if args.measure:
        from tqdm import tqdm

        seeds = range(args.seed, args.seed + args.episodes)
        wins = sum(expert_episode(args.task, s).success for s in tqdm(seeds, desc=f"expert {args.task}"))
        print(f"{args.task}: replay succeeded {wins}/{len(seeds)} (seeds {seeds.start}-{seeds.stop - 1})")
        return
    if args.root is None:
        parser.error("--root is required unless --measure")
    recording = record_expert_dataset(
        args.root,
        args.task,
        args.episodes,
        args.seed,
        args.repo_id or f"local/aloha_expert_{args.task}",
        args.max_attempts,
        args.frames,
        progress=True,
    )
    print(f"{args.task}: kept {recording.kept}/{recording.attempted} attempted episodes in {recording.root}")


if __name__ == "__main__":
    main()
