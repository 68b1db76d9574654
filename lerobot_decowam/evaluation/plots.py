"""Pictures of results: replayed action chunks and frames against the recording, closed-loop stage progress."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_action_chunks(examples: dict[str, object], names: list[str], channels: list[int], path: str | Path) -> Path:
    """One panel per channel: the recorded chunk and each model's prediction (normalized units)."""
    fig, axes = plt.subplots(len(channels), 1, figsize=(7, 1.6 * len(channels)), sharex=True)
    axes = np.atleast_1d(axes)
    first = next(iter(examples.values()))
    for ax, channel in zip(axes, channels, strict=True):
        ax.plot(first.recorded_actions[:, channel], color="black", linewidth=2, label="recorded")
        for label, example in examples.items():
            ax.plot(example.predicted_actions[:, channel], label=label)
        ax.set_ylabel(names[channel] if channel < len(names) else str(channel), rotation=0, ha="right")
    axes[0].legend(loc="upper right", fontsize=7, ncol=len(examples) + 1)
    axes[-1].set_xlabel("step of the action chunk")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_frames(examples: dict[str, object], path: str | Path) -> Path:
    """A grid: the recorded future frames on top, each model's predicted frames below."""
    first = next(iter(examples.values()))
    rows = [("recorded", first.recorded_frames)] + [(k, e.predicted_frames) for k, e in examples.items()]
    steps = first.recorded_frames.shape[0]
    fig, axes = plt.subplots(len(rows), steps, figsize=(1.2 * steps, 1.3 * len(rows)))
    for r, (label, frames) in enumerate(rows):
        for t in range(steps):
            ax = axes[r, t]
            ax.imshow(np.clip(frames[t].transpose(1, 2, 0), 0, 1))
            ax.set_xticks([])
            ax.set_yticks([])
            if t == 0:
                ax.set_ylabel(label, fontsize=7)
            if r == 0:
                ax.set_title(f"+{t + 1}", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_stage_rates(
    rates: dict[str, dict[str, float]],
    stages: Sequence[str],
    path: str | Path,
    ylabel: str = "cumulative completion (%)",
) -> Path:
    """Grouped bars of rates in percent: one group per stage (or measure), one bar per model."""
    fig, ax = plt.subplots(figsize=(7, 3))
    width = 0.8 / len(rates)
    for i, (name, row) in enumerate(rates.items()):
        ax.bar(np.arange(len(stages)) + i * width, [row[s] for s in stages], width, label=name)
    ax.set_xticks(np.arange(len(stages)) + 0.4 - width / 2, stages)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_reach(points: dict[str, np.ndarray], path: str | Path) -> Path:
    """Where each model's gripper first closed against where its base docked, ahead and to the side:
    one panel per axis, the cube's offset from the docked base (m) against the gripper's centre
    seen from the cube (mm); `points` are `reach.reach_points` rows per model. A flat cloud is an
    arm that reaches for the cube, a slope of -1 one that replays a single reach."""
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for axis, (ax, name) in enumerate(zip(axes, ("ahead", "side"), strict=True)):
        for model, rows in points.items():
            if len(rows):
                ax.scatter(rows[:, axis], 1000 * rows[:, 2 + axis], s=14, label=model)
        ax.axhline(0.0, color="grey", lw=0.8)
        ax.set_xlabel(f"cube {name} of the docked base (m)")
        ax.set_ylabel(f"closure {name} of the cube (mm)")
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_learning_curves(
    steps: Sequence[int],
    replayed: dict[str, Sequence[float]],
    losses: dict[str, Sequence[float]],
    path: str | Path,
    goal: float | None = None,
    smooth: int = 25,
    loss_steps: dict[str, Sequence[int]] | None = None,
) -> Path:
    """Two panels: replayed metrics against training steps (log scale), and each loss term per step.

    `replayed` maps a label to one value per entry of `steps`; each loss curve is a running mean
    over `smooth` entries, so the flow-matching loss's noise-level sampling does not hide its trend.
    `loss_steps` gives each loss curve's training steps where they are not 1, 2, 3, ...
    """
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for label, values in replayed.items():
        top.plot(steps, values, marker="o", markersize=3, label=label)
    if goal is not None:
        top.axhline(goal, color="grey", linestyle="--", linewidth=1, label=f"goal {goal:g}")
    top.set_yscale("log")
    top.set_ylabel("replay")
    top.legend(fontsize=8)
    for name, values in losses.items():
        values = np.asarray(values, dtype=np.float64)
        window = max(1, min(smooth, len(values)))
        running = np.convolve(values, np.ones(window) / window, mode="valid")
        at = np.asarray(loss_steps[name]) if loss_steps else np.arange(1, len(values) + 1)
        bottom.plot(at[window - 1 :], running, label=name, linewidth=1)
    bottom.set_yscale("log")
    bottom.set_xlabel("training step")
    bottom.set_ylabel(f"loss (running mean of {smooth})" if smooth > 1 else "loss")
    bottom.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_start_commands(points: dict[str, dict[str, tuple[list, list]]], path: str | Path) -> Path:
    """One panel per base channel: each checkpoint's predicted first command against the recorded one.

    `points[checkpoint][channel]` is (predicted, recorded) over episodes; the diagonal is a policy that
    follows the images in full, a flat row one that commands the same in every episode.
    """
    channels = list(next(iter(points.values())))
    fig, axes = plt.subplots(1, len(channels), figsize=(3.4 * len(channels), 3.3))
    axes = np.atleast_1d(axes)
    for ax, channel in zip(axes, channels, strict=True):
        low, high = np.inf, -np.inf
        for label, by_channel in points.items():
            predicted, recorded = by_channel[channel]
            ax.scatter(recorded, predicted, s=12, alpha=0.7, label=label)
            low, high = min(low, *recorded, *predicted), max(high, *recorded, *predicted)
        ax.plot([low, high], [low, high], color="black", linewidth=1, linestyle="--")
        ax.set_title(channel)
        ax.set_xlabel("recorded")
    axes[0].set_ylabel("predicted")
    axes[-1].legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
