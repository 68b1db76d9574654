"""A Stage-2 checkpoint pushed through LeRobot's own `push_model_to_hub`, with the Hub replaced at its API boundary.

No network: `HfApi.create_repo`, `HfApi.upload_folder` and the model card's
server-side `ModelCard.validate` are the only stand-ins,
and the uploaded folder (what the Hub would receive, after LeRobot's allow
patterns) is reloaded as a checkpoint.
"""

from __future__ import annotations

import fnmatch
import shutil

import torch
from huggingface_hub import HfApi, ModelCard
from lerobot.configs.default import DatasetConfig
from lerobot.configs.train import TrainPipelineConfig

from lerobot_decowam.language import write_task_embeddings
from lerobot_decowam.modeling_decowam import DecowamPolicy

from .conftest import live_batch, perturb_paths, tiny_config


class _RepoInfo:
    def __init__(self, repo_id: str) -> None:
        self.repo_id = repo_id


class _CommitInfo:
    class repo_url:  # noqa: N801  (mirrors huggingface_hub's attribute)
        url = "https://huggingface.co/you/decowam-test"


def test_push_model_to_hub_uploads_a_loadable_stage2_checkpoint(stage1_dir, tmp_path, monkeypatch):
    obs = live_batch()
    write_task_embeddings(tmp_path / "dataset", sorted(set(obs["task"])), preset="tiny")
    config = tiny_config(stage=2, backbone_path=str(stage1_dir), text_embeddings_path=str(tmp_path / "dataset"))
    config.repo_id = "you/decowam-test"
    policy = perturb_paths(DecowamPolicy(config))
    remote = tmp_path / "remote"

    def upload_folder(self, *, folder_path, allow_patterns, ignore_patterns, **_):
        for path in folder_path.rglob("*"):
            name = path.relative_to(folder_path).as_posix()
            kept = any(fnmatch.fnmatch(name, p) for p in allow_patterns)
            if path.is_file() and kept and not any(fnmatch.fnmatch(name, p) for p in ignore_patterns):
                (remote / name).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(path, remote / name)
        return _CommitInfo()

    monkeypatch.setattr(HfApi, "create_repo", lambda self, repo_id, **_: _RepoInfo(repo_id))
    monkeypatch.setattr(HfApi, "upload_folder", upload_folder)
    monkeypatch.setattr(ModelCard, "validate", lambda self, **_: None)
    train_config = TrainPipelineConfig(dataset=DatasetConfig(repo_id="local/toy"), policy=config)
    policy.push_model_to_hub(train_config)

    uploaded = sorted(p.name for p in remote.iterdir())
    for name in ("config.json", "model.safetensors", "README.md", "train_config.json", "text_embeddings.safetensors"):
        assert name in uploaded, uploaded
    shutil.rmtree(tmp_path / "dataset")
    reloaded = DecowamPolicy.from_pretrained(remote)
    assert torch.equal(reloaded.predict_action_chunk(obs), policy.predict_action_chunk(obs))
