"""Task progress in the paper's closed-loop protocol: approach, grasp, transport, placement, success.

Stages are cumulative: stage k counts once stages 0..k-1 have been reached, at that
control step or earlier, so every rate is over all attempts and the rates never rise
along the table. The simulated task says which stage conditions hold at a given moment
(`LeggedPickPlace.stage_conditions`); `StageTracker` turns those into progress.

In `lerobot-eval`, the env's reward is the fraction of stages reached so far, so the
`max_rewards` LeRobot records per episode in `eval_info.json` is that episode's final
progress. `python -m lerobot_decowam.sim.legged.progress --eval NAME=eval_info.json ...`
turns one or more such files into the cumulative completion table and a bar chart, and, where
the env wrote its episode records beside them (`robustness`), into the paper's Table VII(a)
and (b) (`measures.{md,json,png}`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

STAGES = ("approach", "grasp", "transport", "placement", "success")


class StageTracker:
    """The highest stage reached in one episode and the control step each stage was first reached at."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.reached = 0
        self.first_step: list[int | None] = [None] * len(STAGES)
        self.steps = 0

    def update(self, conditions: Sequence[bool]) -> int:
        """Take this step's per-stage conditions (in `STAGES` order); return the number of stages reached."""
        if len(conditions) != len(STAGES):
            raise ValueError(f"expected {len(STAGES)} stage conditions {STAGES}, got {len(conditions)}.")
        while self.reached < len(STAGES) and conditions[self.reached]:
            self.first_step[self.reached] = self.steps
            self.reached += 1
        self.steps += 1
        return self.reached

    @property
    def fraction(self) -> float:
        """Progress in [0, 1]: the env's reward."""
        return self.reached / len(STAGES)


def stages_reached(eval_info: dict, source: str = "eval_info.json") -> list[int]:
    """Each episode's number of stages reached, from the `max_rewards` lerobot-eval records per task."""
    tasks = eval_info.get("per_task")
    if not tasks:
        raise ValueError(f"{source} has no `per_task` records; expected the eval_info.json of lerobot-eval.")
    reached = []
    for task in tasks:
        for episode, max_reward in enumerate(task["metrics"]["max_rewards"]):
            count = max_reward * len(STAGES)
            if not (-1e-6 < count < len(STAGES) + 1e-6) or abs(count - round(count)) > 1e-6:
                raise ValueError(
                    f"{source}: episode {episode} of task {task['task_group']}/{task['task_id']} has max_reward "
                    f"{max_reward}, which is not a multiple of 1/{len(STAGES)}; expected an `armdog_sim` evaluation."
                )
            reached.append(round(count))
    return reached


def completion_rates(reached: Sequence[int]) -> dict[str, float]:
    """Cumulative completion rate of each stage, in percent of all episodes."""
    reached = np.asarray(reached)
    return {stage: float(100.0 * (reached > k).mean()) for k, stage in enumerate(STAGES)}


def markdown_table(rates: dict[str, dict[str, float]], episodes: dict[str, int]) -> str:
    lines = [
        "| model | episodes | " + " | ".join(f"{stage} (%)" for stage in STAGES) + " |",
        "|---|---:|" + "---:|" * len(STAGES),
    ]
    for name, row in rates.items():
        lines.append(f"| {name} | {episodes[name]} | " + " | ".join(f"{row[s]:.1f}" for s in STAGES) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--eval", action="append", required=True, metavar="NAME=PATH",
        help="a lerobot-eval eval_info.json, repeatable; one NAME may name its evaluations under each perturbation",
    )  # fmt: skip
    parser.add_argument("--output", type=Path, required=True, help="folder for stage_progress.* and measures.*")
    args = parser.parse_args(argv)
    from .robustness import load_records, perturbation_kind  # numpy only

    rates, counts, by_model = {}, {}, {}
    try:
        for item in args.eval:
            name, sep, path = item.partition("=")
            if not sep or not name or not path:
                raise ValueError(f"--eval {item!r} must be NAME=PATH.")
            try:
                info = json.loads(Path(path).read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"--eval {path} cannot be read as JSON ({exc}).") from exc
            reached = stages_reached(info, path)
            records = load_records(Path(path), info)
            kind = perturbation_kind(records)
            if kind in by_model.get(name, {}) or (kind == "none" and name in rates):
                raise ValueError(
                    f"--eval {name} is given twice for perturbation {kind!r}; expected one evaluation each."
                )
            if records is not None:
                by_model.setdefault(name, {})[kind] = records
            if kind == "none":  # the stage table is the unperturbed protocol
                rates[name], counts[name] = completion_rates(reached), len(reached)
    except ValueError as exc:
        print(f"progress: {exc}", file=sys.stderr)
        return 2
    from ...evaluation.plots import plot_stage_rates  # here: the env workers import this module, not matplotlib

    args.output.mkdir(parents=True, exist_ok=True)
    if rates:
        table = markdown_table(rates, counts)
        (args.output / "stage_progress.md").write_text(table)
        (args.output / "stage_progress.json").write_text(json.dumps({"episodes": counts, "rates": rates}, indent=2))
        plot_stage_rates(rates, STAGES, args.output / "stage_progress.png")
        print(table)
    if by_model:
        from .robustness import write_tables

        try:
            print(write_tables(by_model, args.output))
        except ValueError as exc:  # a record this version cannot read back, in one sentence
            print(f"progress: {exc}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
