"""Shared benchmark helpers: interleaved timing, device sync, the suite's configs, BENCHMARKS.md sections."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from pathlib import Path


def interleaved_medians(candidates: dict[str, Callable[[], object]], repeats: int, warmup: int = 2) -> dict[str, float]:
    """Median seconds per call of each candidate, calling them round-robin `repeats` times."""
    for _ in range(warmup):
        for run in candidates.values():
            run()
    samples: dict[str, list[float]] = {name: [] for name in candidates}
    for _ in range(repeats):
        for name, run in candidates.items():
            start = time.perf_counter()
            run()
            samples[name].append(time.perf_counter() - start)
    return {name: statistics.median(values) for name, values in samples.items()}


def synchronize(device: str) -> None:
    """Wait for a GPU's queued work, so wall-clock timing covers it."""
    if device.startswith("cuda"):
        import torch

        torch.cuda.synchronize()


def suite_config(preset: str, stage: int, device: str, dtype: str, **overrides):
    """A `DecowamConfig` for timing runs: Stage 2 embeds its backbone, and at `paper` the frozen parts are
    of kind `random` (Wan2.2's VAE architecture, UMT5-XXL-wide contexts), so nothing is downloaded."""
    from lerobot_decowam.configuration_decowam import DecowamConfig

    frozen = {"vae_kind": "random", "text_encoder_kind": "random"} if preset == "paper" else {}
    return DecowamConfig(
        preset=preset, stage=stage, backbone_embedded=stage == 2, base_model_id="", device=device,
        torch_dtype=dtype, **frozen, **overrides,
    )  # fmt: skip


def replace_section(markdown: Path, begin: str, end: str, lines: list[str]) -> None:
    """Put `lines` between the markers `begin` and `end` of `markdown`, or append them with the markers."""
    block = "\n".join([begin, *lines, end])
    text = markdown.read_text()
    if begin in text:
        head, _, rest = text.partition(begin)
        text = head + block + rest.partition(end)[2]
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    markdown.write_text(text)
