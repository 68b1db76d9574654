"""A PushT expert: a push planner that reads the simulator state and tries its pushes in a copy of it.

At each decision the planner lists pushes: a contact point on the T's outline (every
`CONTACT_SPACING` px), the agent brought there from outside (around the block when the straight
way crosses it) and driven `PUSH_LENGTHS` px along the inward normal. Each push is simulated in a
second `PushTEnv` set to the true state (positions and velocities of agent and block), and the one
that leaves the T's outline closest to the goal's (mean distance of its 8 corners, plus a small
cost per step) is executed in the real env; then it plans again. The env's own dynamics judge every
push, so nothing about contact is modelled here. An episode succeeds when the env reports
coverage above its 95% threshold, as `lerobot-eval --env.type=pusht` counts it.

Record N demonstrations (only successful episodes are kept):
    python -m lerobot_decowam.sim.pusht_expert --episodes 50 --root DIR
Measure the success rate over seeds 0..49 without recording:
    python -m lerobot_decowam.sim.pusht_expert --episodes 50 --measure
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

# The T of `PushTEnv.add_tee` (scale 30, length 4) in its body frame: the bar on top of the stem.
OUTLINE = np.array([(-60, 0), (60, 0), (60, 30), (15, 30), (15, 120), (-15, 120), (-15, 30), (-60, 30)], float)
CENTER = np.array([0.0, 45.0])  # the T's centre of gravity in its body frame
AGENT_RADIUS = 15.0
CLEARANCE = 5.0  # gap between agent and T where a push starts (px)
DETOUR_RADIUS = 100.0  # circle around the T's centre that approaches follow (its corners are within 77 px)
CONTACT_SPACING = 20.0  # px between contact points along the outline
PUSH_LENGTHS = (6.0, 15.0, 35.0)  # px the agent drives into the T
APPROACH_SPEED, PUSH_SPEED = 25.0, 8.0  # px per control step of the commanded target
HOLD_STEPS = 2  # steps the target is held at the end of a push, so the block comes to rest
STEP_COST = 0.02  # px of outline error one control step is worth: prefers short pushes among equals
EPISODE_STEPS = 300  # `--env.type=pusht`'s episode_length
WORKSPACE = (10.0, 502.0)  # commanded targets stay inside the walls


def rotation(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def to_world(position: np.ndarray, angle: float, points: np.ndarray) -> np.ndarray:
    """Body-frame `points` (N, 2) of a pymunk body at `position`, `angle` in world coordinates."""
    return np.asarray(position) + points @ rotation(angle).T


def outline_error(sim) -> float:
    """Mean distance (px) between the T's outline corners and the goal's: 0 exactly on the goal."""
    block = to_world(np.array(sim.block.position), sim.block.angle, OUTLINE)
    goal = to_world(sim.goal_pose[:2], sim.goal_pose[2], OUTLINE)
    return float(np.linalg.norm(block - goal, axis=1).mean())


def _contacts() -> tuple[np.ndarray, np.ndarray]:
    """Contact points (N, 2) along the outline's edges and their outward unit normals (N, 2)."""
    points, normals = [], []
    ends = np.roll(OUTLINE, -1, axis=0)
    clockwise = np.sum(OUTLINE[:, 0] * ends[:, 1] - ends[:, 0] * OUTLINE[:, 1]) < 0
    for start, end in zip(OUTLINE, ends, strict=True):
        edge = end - start
        tangent = edge / np.linalg.norm(edge)
        normal = np.array([-tangent[1], tangent[0]]) if clockwise else np.array([tangent[1], -tangent[0]])
        count = max(1, int(np.linalg.norm(edge) // CONTACT_SPACING))
        for k in range(count):
            points.append(start + edge * (k + 0.5) / count)
            normals.append(normal)
    return np.array(points), np.array(normals)


CONTACTS, NORMALS = _contacts()


@dataclass(frozen=True)
class BodyState:
    """What a `PushTEnv` step depends on: agent and block poses and velocities."""

    agent: tuple[float, float]
    agent_velocity: tuple[float, float]
    block: tuple[float, float]
    block_angle: float
    block_velocity: tuple[float, float]
    block_angular_velocity: float

    @classmethod
    def of(cls, sim) -> BodyState:
        return cls(
            tuple(sim.agent.position),
            tuple(sim.agent.velocity),
            tuple(sim.block.position),
            float(sim.block.angle),
            tuple(sim.block.velocity),
            float(sim.block.angular_velocity),
        )

    def apply(self, sim) -> None:
        sim.agent.position, sim.agent.velocity = self.agent, self.agent_velocity
        # The angle first: pymunk rotates about the centre of gravity, which would move the position.
        sim.block.angle = self.block_angle
        sim.block.position, sim.block.velocity = self.block, self.block_velocity
        sim.block.angular_velocity = self.block_angular_velocity


def _line(start: np.ndarray, end: np.ndarray, speed: float) -> list[np.ndarray]:
    """Targets from `start` (exclusive) to `end` (inclusive), at most `speed` px apart."""
    count = max(1, int(np.ceil(np.linalg.norm(end - start) / speed)))
    return [start + (end - start) * (k + 1) / count for k in range(count)]


def approach(agent: np.ndarray, start: np.ndarray, center: np.ndarray) -> list[np.ndarray]:
    """Targets that bring the agent to `start`: straight, or out to the detour circle, around it and in."""
    way = start - agent
    nearest = agent + np.clip(np.dot(center - agent, way) / (np.dot(way, way) + 1e-9), 0.0, 1.0) * way
    if np.linalg.norm(nearest - center) > 0.8 * DETOUR_RADIUS:
        return _line(agent, start, APPROACH_SPEED)
    bearing_from = np.arctan2(*(agent - center)[::-1])
    bearing_to = np.arctan2(*(start - center)[::-1])
    radius = max(DETOUR_RADIUS, float(np.linalg.norm(agent - center)))
    out = center + radius * np.array([np.cos(bearing_from), np.sin(bearing_from)])
    targets = _line(agent, out, APPROACH_SPEED)
    turn = (bearing_to - bearing_from + np.pi) % (2 * np.pi) - np.pi
    arc = max(1, int(np.ceil(abs(turn) * DETOUR_RADIUS / APPROACH_SPEED)))
    for k in range(arc):
        bearing = bearing_from + turn * (k + 1) / arc
        targets.append(center + DETOUR_RADIUS * np.array([np.cos(bearing), np.sin(bearing)]))
    return targets + _line(targets[-1], start, APPROACH_SPEED)


class PushPlanner:
    """Chooses the next push of a `PushTEnv` by simulating every candidate in a copy of it."""

    def __init__(self, sim) -> None:
        self.model = type(sim)(obs_type="state", block_cog=sim.block_cog, damping=sim.damping)
        self.model.reset(seed=0)

    def _run(self, targets: list[np.ndarray]) -> None:
        for target in targets:
            self.model.step(np.clip(target, *WORKSPACE))

    def next_push(self, sim) -> list[np.ndarray]:
        """Targets (each (2,), px) of the push that brings `sim`'s T closest to the goal.

        When no push improves on standing still, the best one is returned anyway: it moves the agent
        or the T, and the next decision starts from there.
        """
        now = BodyState.of(sim)
        position, angle = np.array(sim.block.position), float(sim.block.angle)
        center = to_world(position, angle, CENTER[None])[0]
        agent = np.array(sim.agent.position)
        best_cost, best = np.inf, None
        for contact, normal in zip(to_world(position, angle, CONTACTS), NORMALS @ rotation(angle).T, strict=True):
            start = contact + normal * (AGENT_RADIUS + CLEARANCE)
            if np.any(start < WORKSPACE[0]) or np.any(start > WORKSPACE[1]):
                continue  # no room between the T and the wall
            way_in = approach(agent, start, center)
            now.apply(self.model)
            self._run(way_in)
            arrived = BodyState.of(self.model)  # shared by every push length from this contact
            for length in PUSH_LENGTHS:
                push = _line(start, start - normal * (CLEARANCE + length), PUSH_SPEED)
                push += [push[-1]] * HOLD_STEPS
                arrived.apply(self.model)
                self._run(push)
                targets = way_in + push
                cost = outline_error(self.model) + STEP_COST * len(targets)
                if cost < best_cost:
                    best_cost, best = cost, targets
        if best is None:  # every contact is against a wall: hold still (the env never starts there)
            return [np.clip(agent, *WORKSPACE).astype(np.float32)]
        return [np.clip(target, *WORKSPACE).astype(np.float32) for target in best]


@dataclass(frozen=True)
class ExpertEpisode:
    """One planned PushT episode: `actions` (T, 2) agent targets in px, as the env takes them."""

    seed: int
    actions: np.ndarray
    success: bool
    coverage: float  # at the last step


def expert_episode(seed: int, env=None, on_step=None, max_steps: int = EPISODE_STEPS) -> ExpertEpisode:
    """Plan and execute one episode from `seed` until the env reports success or `max_steps` steps.

    `env` defaults to an unrendered `PushTEnv`; `on_step(observation, action)` is called before each
    step with the observation the action was planned from (recording uses it).
    """
    if env is None:
        from gym_pusht.envs.pusht import PushTEnv

        env = PushTEnv(obs_type="state")
    observation, _ = env.reset(seed=seed)
    sim = env.unwrapped
    planner = PushPlanner(sim)
    actions, success, coverage = [], False, 0.0
    while len(actions) < max_steps and not success:
        for action in planner.next_push(sim):
            if on_step is not None:
                on_step(observation, action)
            observation, _, success, _, info = env.step(action)
            actions.append(action)
            coverage = float(info["coverage"])
            if success or len(actions) == max_steps:
                break
    return ExpertEpisode(seed, np.array(actions, dtype=np.float32).reshape(-1, 2), bool(success), coverage)


def expert_success_rate(seeds: Sequence[int]) -> float:
    """Fraction of `seeds` whose planned episode reaches the env's success threshold within 300 steps."""
    return float(np.mean([expert_episode(seed).success for seed in seeds]))


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=50, help="episodes to record (or seeds to measure)")
    parser.add_argument("--seed", type=int, default=0, help="first seed")
    parser.add_argument("--root", type=Path, help="dataset directory (must not exist yet)")
    parser.add_argument("--repo-id", default="local/pusht_expert")
    parser.add_argument("--max-attempts", type=int, default=None, help="seeds to try at most (default 2x episodes)")
    parser.add_argument("--measure", action="store_true", help="only report the success rate, record nothing")
    args = parser.parse_args(argv)
    if args.measure:
        from tqdm import tqdm

        seeds = range(args.seed, args.seed + args.episodes)
        episodes = [expert_episode(seed) for seed in tqdm(seeds, desc="pusht expert", unit="episode")]
        wins = sum(episode.success for episode in episodes)
        steps = np.mean([len(episode.actions) for episode in episodes if episode.success] or [np.nan])
        print(
            f"pusht: succeeded {wins}/{len(seeds)} (seeds {seeds.start}-{seeds.stop - 1}), {steps:.0f} steps on average"
        )
        return
    if args.root is None:
        parser.error("--root is required unless --measure")
    from .pusht import record_expert_dataset

    recording = record_expert_dataset(
        args.root, args.episodes, args.seed, args.repo_id, args.max_attempts, progress=True
    )
    print(f"pusht: kept {recording.kept}/{recording.attempted} attempted episodes in {recording.root}")


if __name__ == "__main__":
    main()
