"""The paper's Table VII from per-episode records: (a) success and completion time, (b) the robustness rates.

`lerobot-eval` writes `eval_info.json` itself, with rewards, success and seed per episode and
no room for an env's own measures, so the env writes one record per episode into the folder
named by `--env.episode_records` (`gym_env`); put it in the eval's output folder as
`episodes/` and the records are read from beside `eval_info.json`, checked against it episode
for episode, success included.

Per model, the evaluation without perturbation gives Table VII(a) (success rate, mean
completion time over the successful episodes) and the BD-SR and WBCM-SR columns of (b); the
evaluation with `--env.perturbation.kind=base` gives BDP-SR and the one with `kind=cube` AR-SR
(success over all episodes, a perturbation counting wherever its trigger was reached).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

RECORDS = "episodes"
MEASURE_OF_KIND = {"base": "BDP-SR", "cube": "AR-SR"}
RATES = ("BD-SR", "WBCM-SR", "BDP-SR", "AR-SR")


def load_records(eval_info_path: Path, eval_info: dict) -> list[dict] | None:
    """The env's records beside `eval_info_path`, in the order of its episodes; `None` if there are none.

    `lerobot-eval` seeds episode i with `--seed` + i and lists episodes in that order without
    their seeds, so the records, sorted by seed, must match its episodes one for one, success
    included. Raises ValueError, one sentence, where they do not.
    """
    folder = Path(eval_info_path).parent / RECORDS
    if not folder.is_dir():
        return None
    successes = [bool(s) for task in eval_info.get("per_task", []) for s in task["metrics"]["successes"]]
    paths = sorted(folder.glob("seed_*.json"))
    if len(paths) != len(successes):
        raise ValueError(
            f"{folder} holds {len(paths)} episode records but {eval_info_path} lists {len(successes)} episodes; "
            "expected the records of that evaluation alone."
        )
    records = []
    for episode, (path, success) in enumerate(zip(paths, successes, strict=True)):
        try:
            record = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"{path} cannot be read as an episode record ({exc}).") from exc
        if bool(record["success"]) != success:
            raise ValueError(
                f"{path} says success={record['success']} but episode {episode} of {eval_info_path} says {success}; "
                "the records belong to another evaluation."
            )
        records.append(record)
    kinds = {record["perturbation"]["kind"] for record in records}
    if len(kinds) > 1:
        raise ValueError(f"{folder} mixes perturbations {sorted(kinds)}; expected the records of one evaluation.")
    return records


def perturbation_kind(records: list[dict] | None) -> str:
    return records[0]["perturbation"]["kind"] if records else "none"


def completion(records: list[dict]) -> dict[str, float | None]:
    """Table VII(a): success rate (%) and mean completion time (s) of the successful episodes."""
    times = [record["completion_time_s"] for record in records if record["success"]]
    return {
        "success": 100.0 * len(times) / len(records),
        "completion_time_s": float(np.mean(times)) if times else None,
    }


def docking_pose(records: list[dict]) -> dict[str, float | int | None]:
    """Where the base docked: the cube's distance ahead of it (mean and standard deviation, m) and
    the mean absolute side offset (m) and heading error (rad), over the docked episodes.

    The arm's reach starts from this pose, so a base that docks a few centimetres off the
    expert's pose misses the grasp however well the arm replays the demonstrations.
    """
    offsets = np.array([record["dock_offset"] for record in records if record.get("dock_offset")])
    if not len(offsets):
        return {"docked": 0, "ahead_m": None, "ahead_sd_m": None, "side_m": None, "heading_rad": None}
    return {
        "docked": len(offsets),
        "ahead_m": float(offsets[:, 0].mean()),
        "ahead_sd_m": float(offsets[:, 0].std()),
        "side_m": float(np.abs(offsets[:, 1]).mean()),
        "heading_rad": float(np.abs(offsets[:, 2]).mean()),
    }


# A first closure this near the cube, across the table (ahead and side), is one the fingers can hold.
NEAR_CLOSURE_M = 0.02


def grasp_attempts(records: list[dict]) -> dict[str, float | int | None]:
    """How the gripper first closed: in how many episodes, how far across the table from the cube
    (median, mm) and how high above its centre (median, mm), the share of first closures within
    `NEAR_CLOSURE_M`, and of those the share that went on to the grasp stage (the cube lifted).

    Records without the closure fields (older evaluations) count as episodes without a closure.
    """
    closed = [record for record in records if record.get("first_closure_tcp_from_cube")]
    if not closed:
        return {"closed": 0, "across_mm": None, "above_mm": None, "near_pct": None, "near_lifted_pct": None}
    offsets = np.array([record["first_closure_tcp_from_cube"] for record in closed])
    across = np.hypot(offsets[:, 0], offsets[:, 1])
    near = [record for record, distance in zip(closed, across, strict=True) if distance <= NEAR_CLOSURE_M]
    lifted = [record for record in near if record["stage_times_s"].get("grasp") is not None]
    return {
        "closed": len(closed),
        "across_mm": float(1000 * np.median(across)),
        "above_mm": float(1000 * np.median(offsets[:, 2])),
        "near_pct": 100.0 * len(near) / len(closed),
        "near_lifted_pct": 100.0 * len(lifted) / len(near) if near else None,
    }


def carry_outcomes(records: list[dict]) -> dict[str, float | int | None]:
    """What followed each grasp: in how many episodes the transport stage was reached, and of the
    others in how many the hold was lost (after a median `held_s`) or kept to the episode's end,
    with how far the cube was carried (median, mm) in those.

    Records without the carry field (older evaluations) count as episodes without a grasp.
    """
    grasped = [record for record in records if record.get("carry")]
    stalled = [record for record in grasped if record["stage_times_s"].get("transport") is None]
    lost = [record["carry"] for record in stalled if record["carry"]["hold_lost_s"] is not None]
    return {
        "grasped": len(grasped),
        "transported": len(grasped) - len(stalled),
        "lost": len(lost),
        "held_to_end": len(stalled) - len(lost),
        "lost_after_s": float(np.median([carry["held_s"] for carry in lost])) if lost else None,
        "carried_mm": float(1000 * np.median([r["carry"]["carried_m"] for r in stalled])) if stalled else None,
    }


def robustness_rates(by_kind: dict[str, list[dict]]) -> dict[str, float | None]:
    """Table VII(b) for one model from its records per perturbation kind; `None` where not evaluated."""
    rates: dict[str, float | None] = dict.fromkeys(RATES)
    nominal = by_kind.get("none")
    if nominal:
        rates["BD-SR"] = 100.0 * np.mean([record["docked"] for record in nominal])
        rates["WBCM-SR"] = 100.0 * np.mean([record["coordinated"] for record in nominal])
    for kind, measure in MEASURE_OF_KIND.items():
        if by_kind.get(kind):
            rates[measure] = 100.0 * np.mean([record["success"] for record in by_kind[kind]])
    return {key: None if value is None else float(value) for key, value in rates.items()}


def _cell(value: float | None, digits: int = 1) -> str:
    return "" if value is None else f"{value:.{digits}f}"


def table_a_lines(table_a: dict[str, dict], episodes: dict[str, dict[str, int]]) -> list[str]:
    """Table VII(a) as markdown rows: success and mean completion time of each model."""
    lines = ["| model | episodes | success (%) | mean completion time (s) |", "|---|---:|---:|---:|"]
    for name, row in table_a.items():
        lines.append(
            f"| {name} | {episodes[name].get('none', 0)} | {_cell(row['success'])} | "
            f"{_cell(row['completion_time_s'], 2)} |"
        )
    return lines


def table_b_lines(table_b: dict[str, dict], episodes: dict[str, dict[str, int]]) -> list[str]:
    """Table VII(b) as markdown rows, with the episodes each rate counts (nominal, pushed, cube taken)."""
    lines = ["| model | " + " | ".join(f"{r} (%)" for r in RATES) + " | episodes (none / base / cube) |"]
    lines.append("|---|" + "---:|" * len(RATES) + "---:|")
    for name, row in table_b.items():
        counts = " / ".join(str(episodes[name].get(kind, 0)) for kind in ("none", *MEASURE_OF_KIND))
        lines.append(f"| {name} | " + " | ".join(_cell(row[r]) for r in RATES) + f" | {counts} |")
    return lines


def docking_lines(docking: dict[str, dict]) -> list[str]:
    """Where each model's base docked, as markdown rows; none where no model docked."""
    docked = {name: row for name, row in docking.items() if row["docked"]}
    if not docked:
        return []
    lines = ["| model | docked episodes | ahead (m) | ahead, sd (m) | abs side (m) | abs heading (rad) |"]
    lines.append("|---|---:|---:|---:|---:|---:|")
    for name, row in docked.items():
        lines.append(
            f"| {name} | {row['docked']} | {row['ahead_m']:.3f} | {row['ahead_sd_m']:.3f} | "
            f"{row['side_m']:.3f} | {row['heading_rad']:.3f} |"
        )
    return lines


def closure_lines(closures: dict[str, dict]) -> list[str]:
    """How each model's gripper first closed, as markdown rows; none where no gripper closed."""
    closed = {name: row for name, row in closures.items() if row["closed"]}
    if not closed:
        return []
    near = f"{1000 * NEAR_CLOSURE_M:.0f} mm"
    lines = [
        f"| model | episodes with a closure | across the table (mm) | above the cube (mm) | within {near} (%) "
        f"| of those, lifted (%) |",
        "|---|---:|---:|---:|---:|---:|",
    ]
    for name, row in closed.items():
        lines.append(
            f"| {name} | {row['closed']} | {row['across_mm']:.0f} | {row['above_mm']:.0f} | "
            f"{_cell(row['near_pct'], 0)} | {_cell(row['near_lifted_pct'], 0)} |"
        )
    return lines


def approach_lines(approach: dict[str, dict]) -> list[str]:
    """Each model's approach and success by where the cube started (`approach.approach_by_side`), as
    markdown rows of episodes / approach (%) / success (%) per side; none without episodes."""
    from .approach import SIDE_M, SIDES

    if not approach:
        return []
    far = f"{100 * SIDE_M:.0f} cm"
    heads = {"right": f"right, {far} or more", "ahead": f"within {far}", "left": f"left, {far} or more"}
    lines = ["| model | " + " | ".join(heads[side] for side in SIDES) + " |", "|---|" + "---:|" * len(SIDES)]
    for name, sides in approach.items():
        cells = [f"{row['episodes']} / {_cell(row['approach_pct'], 0)} / {_cell(row['success_pct'], 0)}"
                 for row in (sides[side] for side in SIDES)]  # fmt: skip
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def reach_lines(reach: dict[str, dict]) -> list[str]:
    """How much of each model's docking error its arm made up at the first closure, as markdown
    rows (`reach.made_up`); none where no model has a closure to fit."""
    fitted = {name: row for name, row in reach.items() if row["episodes"]}
    if not fitted:
        return []
    lines = ["| model | episodes | made up ahead (%) | made up to the side (%) |", "|---|---:|---:|---:|"]
    for name, row in fitted.items():
        lines.append(f"| {name} | {row['episodes']} | {_cell(row['ahead_pct'], 0)} | {_cell(row['side_pct'], 0)} |")
    return lines


def carry_lines(carries: dict[str, dict]) -> list[str]:
    """What followed each model's grasps, as markdown rows; none where no model grasped."""
    grasped = {name: row for name, row in carries.items() if row["grasped"]}
    if not grasped:
        return []
    lines = [
        "| model | episodes with a grasp | transported | hold lost before the transport | after (s, median) "
        "| held to the end, not transported | carried before failing (mm, median) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, row in grasped.items():
        lines.append(
            f"| {name} | {row['grasped']} | {row['transported']} | {row['lost']} | {_cell(row['lost_after_s'])} "
            f"| {row['held_to_end']} | {_cell(row['carried_mm'], 0)} |"
        )
    return lines


def markdown_tables(
    table_a: dict[str, dict],
    table_b: dict[str, dict],
    episodes: dict[str, dict[str, int]],
    docking: dict[str, dict],
    closures: dict[str, dict] | None = None,
    carries: dict[str, dict] | None = None,
    reach: dict[str, dict] | None = None,
    approach: dict[str, dict] | None = None,
) -> str:
    lines = ["Table VII(a)", "", *table_a_lines(table_a, episodes), "", "Table VII(b)", ""]
    lines += table_b_lines(table_b, episodes)
    starts = approach_lines(approach or {})
    if starts:
        lines += ["", "By where the cube started across the table from the base (episodes / approach % / success %)",
                  "", *starts]  # fmt: skip
    docked = docking_lines(docking)
    if docked:
        lines += ["", "Docking pose (the cube seen from the docked base)", "", *docked]
    closed = closure_lines(closures or {})
    if closed:
        lines += ["", "First closure of the gripper (its centre seen from the cube; medians)", "", *closed]
    made_up = reach_lines(reach or {})
    if made_up:
        lines += ["", "Docking error made up by the arm at the first closure (100: all of it, 0: none)", "", *made_up]
    carried = carry_lines(carries or {})
    if carried:
        lines += ["", "After the grasp", "", *carried]
    return "\n".join(lines) + "\n"


def write_tables(by_model: dict[str, dict[str, list[dict]]], output: Path) -> str:
    """`measures.{md,json,png}` and `reach.png` in `output` from each model's records per perturbation kind."""
    from ...evaluation.plots import plot_reach, plot_stage_rates
    from .approach import approach_by_side
    from .reach import made_up, reach_points

    table_a = {name: completion(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    table_b = {name: robustness_rates(kinds) for name, kinds in by_model.items()}
    episodes = {name: {kind: len(records) for kind, records in kinds.items()} for name, kinds in by_model.items()}
    docking = {name: docking_pose(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    closures = {name: grasp_attempts(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    carries = {name: carry_outcomes(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    reach = {name: made_up(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    approach = {name: approach_by_side(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    text = markdown_tables(table_a, table_b, episodes, docking, closures, carries, reach, approach)
    (output / "measures.md").write_text(text)
    tables = {"table_vii_a": table_a, "table_vii_b": table_b, "docking": docking, "first_closure": closures,
              "carry": carries, "reach": reach, "approach_by_start": approach}  # fmt: skip
    (output / "measures.json").write_text(json.dumps({"episodes": episodes, **tables}, indent=2))
    charted = {name: {r: row[r] or 0.0 for r in RATES} for name, row in table_b.items()}
    plot_stage_rates(charted, RATES, output / "measures.png", ylabel="success rate (%)")
    points = {name: reach_points(kinds["none"]) for name, kinds in by_model.items() if kinds.get("none")}
    if any(len(p) for p in points.values()):
        plot_reach(points, output / "reach.png")
    return text
