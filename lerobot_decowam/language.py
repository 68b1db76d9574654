"""Text contexts for the action and video experts: encoded once per prompt, or precomputed per task.

A converted dataset can ship `meta/armdog/text_embeddings.safetensors` (one
`[L, D]` context per task, written by `write_task_embeddings`) with a JSON
sidecar naming the encoder, its dimension and the prompt template, so Stage 2
can train without loading a text encoder at all.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import torch
from safetensors.torch import load_file, save_file

EMBEDDINGS_FILE = "text_embeddings.safetensors"
EMBEDDINGS_INFO = "text_embeddings.json"
DATASET_EMBEDDINGS_DIR = Path("meta") / "armdog"

Encoder = Callable[[list[str]], tuple[torch.Tensor, torch.Tensor]]


def encoder_name(config) -> str:
    """A stable name for the text encoder a config uses, recorded with precomputed contexts."""
    if config.text_encoder_kind in ("tiny", "random"):
        width = "" if config.text_encoder_kind == "tiny" else f"-{config.video_dit_config['text_dim']}"
        return f"decowam-{config.text_encoder_kind}{width}-umt5-bytes/max_len={config.tokenizer_max_len}"
    return f"{config.text_encoder_model_id}/max_len={config.tokenizer_max_len}"


class TaskEmbeddingTable:
    """Precomputed contexts `{task: ([L, D], [L])}` with the encoder and template they were made with."""

    def __init__(self, contexts: dict[str, torch.Tensor], masks: dict[str, torch.Tensor], info: dict) -> None:
        self.contexts = contexts
        self.masks = masks
        self.info = info

    @classmethod
    def load(cls, path: str | Path) -> TaskEmbeddingTable:
        """Load from a dataset root, its `meta/armdog/` folder, or the `.safetensors` file itself."""
        path = Path(path)
        if path.is_dir():
            nested = path / DATASET_EMBEDDINGS_DIR / EMBEDDINGS_FILE
            path = nested if nested.exists() else path / EMBEDDINGS_FILE
        info_path = path.with_name(EMBEDDINGS_INFO)
        if not path.exists() or not info_path.exists():
            raise FileNotFoundError(f"No precomputed text embeddings at {path} (with {info_path.name} beside it).")
        info = json.loads(info_path.read_text())
        tensors = load_file(str(path))
        contexts, masks = {}, {}
        for index, task in enumerate(info["tasks"]):
            contexts[task] = tensors[f"context.{index}"]
            masks[task] = tensors[f"mask.{index}"].bool()
        return cls(contexts, masks, info)

    def save(self, directory: str | Path) -> Path:
        """Write the table as `EMBEDDINGS_FILE` + `EMBEDDINGS_INFO` in `directory`; returns the tensor file."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        tensors = {}
        for index, task in enumerate(self.info["tasks"]):
            tensors[f"context.{index}"] = self.contexts[task].float().contiguous()
            tensors[f"mask.{index}"] = self.masks[task].to(torch.uint8).contiguous()
        save_file(tensors, str(directory / EMBEDDINGS_FILE))
        (directory / EMBEDDINGS_INFO).write_text(json.dumps(self.info, indent=2) + "\n")
        return directory / EMBEDDINGS_FILE

    def check_compatible(self, config) -> None:
        expected = {"encoder": encoder_name(config), "prompt_template": config.prompt_template}
        for key, value in expected.items():
            if self.info.get(key) != value:
                raise ValueError(
                    f"Precomputed text embeddings were made with {key}={self.info.get(key)!r}, "
                    f"but this policy uses {value!r}; recompute them for this configuration."
                )

    def lookup(self, tasks: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        missing = sorted({t for t in tasks if t not in self.contexts})
        if missing:
            raise KeyError(f"Tasks {missing} have no precomputed text embedding; known tasks: {sorted(self.contexts)}.")
        return torch.stack([self.contexts[t] for t in tasks]), torch.stack([self.masks[t] for t in tasks])


class PromptContexts:
    """Contexts for a batch of tasks: from the precomputed table, else encoded once per distinct prompt."""

    def __init__(self, template: str, encoder: Encoder | None, table: TaskEmbeddingTable | None = None) -> None:
        self.template = template
        self.encoder = encoder
        self.table = table
        self.cache: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}

    def __call__(self, tasks: Sequence[str]) -> tuple[torch.Tensor, torch.Tensor]:
        tasks = [str(t) for t in tasks]
        if self.table is not None and (self.encoder is None or all(t in self.table.contexts for t in tasks)):
            return self.table.lookup(tasks)
        if self.encoder is None:
            raise ValueError("No text encoder is loaded and no precomputed embeddings were given for these tasks.")
        prompts = [self.template.format(task=t) for t in tasks]
        new = sorted({p for p in prompts if p not in self.cache})
        if new:
            contexts, masks = self.encoder(new)
            for prompt, context, mask in zip(new, contexts, masks, strict=True):
                self.cache[prompt] = (context.detach(), mask.detach())
        return (
            torch.stack([self.cache[p][0] for p in prompts]),
            torch.stack([self.cache[p][1] for p in prompts]),
        )


def encode_tasks(tasks: Sequence[str], preset: str = "tiny") -> tuple[TaskEmbeddingTable, dict]:
    """Encode `tasks` with the text encoder of `preset` (offline for `tiny`)."""
    from .backbone.frozen_parts import build_text_encoder, build_tokenizer
    from .configuration_decowam import DecowamConfig

    config = DecowamConfig(preset=preset, device="cpu")
    dtype = torch.float32
    text_dim = int(config.video_dit_config["text_dim"])
    text_encoder = build_text_encoder(config.text_encoder_kind, config.text_encoder_model_id, dtype, "cpu", text_dim)
    tokenizer = build_tokenizer(config.text_encoder_kind, config.tokenizer_model_id, config.tokenizer_max_len)
    tasks = list(dict.fromkeys(str(t) for t in tasks))
    prompts = [config.prompt_template.format(task=t) for t in tasks]
    with torch.no_grad():
        ids, mask = tokenizer(prompts, return_mask=True, add_special_tokens=True)
        contexts = text_encoder(ids, mask.bool())
        # Zero the padding and attend to every position, exactly as `FastWAM.encode_prompt` does.
        contexts = contexts * mask.unsqueeze(-1).to(contexts.dtype)
    masks = torch.ones_like(mask, dtype=torch.bool)
    info = {
        "encoder": encoder_name(config),
        "dim": int(contexts.shape[-1]),
        "max_len": int(contexts.shape[1]),
        "prompt_template": config.prompt_template,
        "preset": preset,
        "tasks": tasks,
    }
    table = TaskEmbeddingTable(dict(zip(tasks, contexts, strict=True)), dict(zip(tasks, masks, strict=True)), info)
    return table, info


def write_task_embeddings(dataset_root: str | Path, tasks: Sequence[str], preset: str = "tiny") -> dict:
    """Write one precomputed context per task under `<dataset_root>/meta/armdog/`; returns the summary."""
    table, info = encode_tasks(tasks, preset)
    table.save(Path(dataset_root) / DATASET_EMBEDDINGS_DIR)
    return {
        **{k: v for k, v in info.items() if k != "tasks"},
        "num_tasks": len(info["tasks"]),
        "files": [str(DATASET_EMBEDDINGS_DIR / EMBEDDINGS_FILE), str(DATASET_EMBEDDINGS_DIR / EMBEDDINGS_INFO)],
    }
