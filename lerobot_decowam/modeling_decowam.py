"""DECOWAM policy: LeRobot's `FastWAMPolicy` with the Stage-2 paths, batched sampling and lean checkpoints."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.fastwam.modeling_fastwam import FastWAMPolicy, _dtype_from_name, batch_device
from lerobot.policies.fastwam.wan import ActionDiT, MoT, WanVideoDiT
from lerobot.policies.rtc.modeling_rtc import RTCProcessor
from lerobot.utils.constants import OBS_STATE
from torch import Tensor

from .action_guidance import ChunkGuidance
from .backbone.frozen_parts import build_text_encoder, build_tokenizer, build_vae, vae_weights_sha256
from .backbone.latent_cache import LatentCache
from .backbone.reference import (
    WEIGHTS_FILE,
    check_architecture,
    load_backbone_into,
    read_backbone_config,
    read_backbone_weights,
    resolve_backbone_dir,
)
from .cameras import camera_video, current_frame, future_frame_padding
from .checkpoints import HUB_KWARGS, checkpoint_file, load_stage2_weights, save_paths_weights
from .configuration_decowam import DecowamConfig
from .evaluation.imagined_video import imagined_timeline, video_frames
from .executed_prefix import ActionPrefix
from .hashing import file_sha256
from .language import EMBEDDINGS_FILE, EMBEDDINGS_INFO, PromptContexts, TaskEmbeddingTable
from .paths import DecowamPaths
from .rtc_queue import lerobot_skips_by_latency, skip_executed_actions_only
from .world_model import DecowamWorldModel

logger = logging.getLogger(__name__)


class DecowamPolicy(FastWAMPolicy):
    """DECOWAM on LeRobot's FastWAM (see `DecowamConfig` for stages, presets and paths)."""

    config_class = DecowamConfig
    name = "decowam"

    def __init__(self, config: DecowamConfig, dataset_stats: dict[str, dict[str, Tensor]] | None = None, **kwargs):
        super().__init__(config, dataset_stats, **kwargs)
        if config.stage == 2:
            self._freeze_backbone()
        table = TaskEmbeddingTable.load(config.text_embeddings_path) if config.text_embeddings_path else None
        if table is not None:
            table.check_compatible(config)
        encoder = self.model.encode_prompt if self.model.text_encoder is not None else None
        self.prompt_contexts = PromptContexts(config.prompt_template, encoder, table)
        self.latent_cache = LatentCache(config.latent_cache, config) if config.latent_cache else None
        self.last_predicted_latents: Tensor | None = None  # read by `lerobot-eval` (see `imagined_video`)
        self._warm_sampler_devices: set[str] = set()
        if config.compile_sampler:
            self.model.compile_action_step(config.compile_backend, config.compile_mode)
        self.init_rtc_processor()

    # ---- construction -------------------------------------------------------------------------

    def _build_core_model(self, config: DecowamConfig) -> DecowamWorldModel:
        # Check a Stage-2 backbone's config before building anything, so a mismatch fails fast.
        backbone_dir = self._check_backbone(config) if config.stage == 2 and not config.backbone_embedded else None
        dtype = _dtype_from_name(config.torch_dtype)
        device = config.device
        video_expert = WanVideoDiT(**config.video_dit_config).to(device=device, dtype=dtype)
        action_expert = ActionDiT(**config.action_dit_config).to(device=device, dtype=dtype)
        mot = MoT(
            mixtures={"video": video_expert, "action": action_expert},
            mot_checkpoint_mixed_attn=config.mot_checkpoint_mixed_attn,
        )
        if config.vae_kind == "pretrained":
            self._pin_vae(config)
        vae = build_vae(config.vae_kind, config.vae_model_id, dtype, device)
        text_encoder = (
            build_text_encoder(
                config.text_encoder_kind,
                config.text_encoder_model_id,
                dtype,
                device,
                text_dim=int(config.video_dit_config["text_dim"]),
            )
            if config.load_text_encoder
            else None
        )
        paths = DecowamPaths(
            config,
            video_hidden_dim=int(config.video_dit_config["hidden_dim"]),
            action_hidden_dim=int(config.action_dit_config["hidden_dim"]),
            latent_channels=int(vae.z_dim),
            num_layers=int(config.video_dit_config["num_layers"]),
        )
        model = DecowamWorldModel(
            paths=paths,
            video_expert=video_expert,
            action_expert=action_expert,
            mot=mot,
            vae=vae,
            text_encoder=text_encoder,
            tokenizer=build_tokenizer(config.text_encoder_kind, config.tokenizer_model_id, config.tokenizer_max_len),
            text_dim=int(config.video_dit_config["text_dim"]),
            proprio_dim=config.model_state_dim,
            action_channels=config.action_dim,
            state_channels=config.proprio_dim,
            hidden_state_channels=config.hidden_state_indices,
            state_dropout=config.state_dropout,
            executed_prefix_max=config.executed_prefix_max,
            camera_views=config.camera_views,
            device=device,
            torch_dtype=dtype,
            video_train_shift=float(config.video_scheduler["train_shift"]),
            video_infer_shift=float(config.video_scheduler["infer_shift"]),
            video_num_train_timesteps=int(config.video_scheduler["num_train_timesteps"]),
            action_train_shift=float(config.action_scheduler["train_shift"]),
            action_infer_shift=float(config.action_scheduler["infer_shift"]),
            action_num_train_timesteps=int(config.action_scheduler["num_train_timesteps"]),
            loss_lambda_video=float(config.loss["lambda_video"]),
            loss_lambda_action=float(config.loss["lambda_action"]),
        )
        if backbone_dir is not None:
            self._load_backbone(model, backbone_dir, config)
        return model

    @staticmethod
    def _check_backbone(config: DecowamConfig) -> Path:
        """Resolve `config.backbone_path` (recording its revision) and check its architecture and VAE."""
        backbone_dir, config.backbone_revision = resolve_backbone_dir(config.backbone_path, config.backbone_revision)
        backbone_config = read_backbone_config(backbone_dir)
        config.adopt_backbone_widths(backbone_config)
        check_architecture(backbone_config, config)
        theirs = backbone_config.get("vae_sha256")
        if theirs is not None and config.vae_sha256 is not None and theirs != config.vae_sha256:
            raise ValueError(
                f"Backbone was trained on the VAE with sha256 {theirs}, but this config pins {config.vae_sha256}; "
                "Stage 2 must see the backbone's latents."
            )
        config.vae_sha256 = config.vae_sha256 or theirs  # the VAE build then verifies its files against it
        return backbone_dir

    @staticmethod
    def _pin_vae(config: DecowamConfig) -> None:
        """Record the pretrained VAE's hash, or refuse files that differ from the recorded one."""
        digest = vae_weights_sha256(config.vae_model_id)
        if config.vae_sha256 is not None and digest != config.vae_sha256:
            raise ValueError(
                f"VAE {config.vae_model_id} has sha256 {digest}, but this model was trained on {config.vae_sha256}; "
                "the VAE's files changed since (refitted or replaced), so its latents are not the trained ones."
            )
        config.vae_sha256 = digest

    @staticmethod
    def _load_backbone(model: DecowamWorldModel, backbone_dir: Path, config: DecowamConfig) -> None:
        """Load the Stage-1 backbone weights into `model`, verifying their sha256 against the config's."""
        digest = file_sha256(backbone_dir / WEIGHTS_FILE)
        if config.backbone_sha256 is not None and digest != config.backbone_sha256:
            raise ValueError(
                f"Backbone {backbone_dir / WEIGHTS_FILE} has sha256 {digest}, but this checkpoint was trained on "
                f"{config.backbone_sha256}; the backbone changed since Stage 2 was trained."
            )
        load_backbone_into(model, read_backbone_weights(backbone_dir))
        config.backbone_sha256 = digest
        logger.info("DECOWAM Stage 2: loaded backbone %s (sha256 %s).", config.backbone_path, digest[:12])

    def _freeze_backbone(self) -> None:
        self.model.mot.requires_grad_(False)
        if self.model.proprio_encoder is not None:
            self.model.proprio_encoder.requires_grad_(False)
        self.model.paths.requires_grad_(True)

    def get_optim_params(self) -> list[Tensor]:
        return [p for p in self.model.parameters() if p.requires_grad]

    # ---- checkpoints --------------------------------------------------------------------------

    @property
    def saves_paths_only(self) -> bool:
        return self.config.stage == 2 and not self.config.backbone_embedded

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        table = self.prompt_contexts.table
        configured, cache = self.config.text_embeddings_path, self.config.latent_cache
        if table is not None:
            # Bundle the precomputed contexts; a relative path resolves against the checkpoint.
            table.save(save_directory)
            self.config.text_embeddings_path = EMBEDDINGS_FILE
        # The latent cache belongs to one training dataset; a checkpoint loads and predicts frames.
        self.config.latent_cache = None
        try:
            if not self.saves_paths_only:
                super()._save_pretrained(save_directory, state_dict=state_dict)
                return
            self.config._save_pretrained(save_directory)
        finally:
            self.config.text_embeddings_path, self.config.latent_cache = configured, cache
        save_paths_weights(state_dict if state_dict is not None else self.state_dict(), save_directory)

    @classmethod
    def from_pretrained(cls, pretrained_name_or_path: str | Path, *, config: DecowamConfig | None = None, **kwargs):
        """LeRobot's `from_pretrained`, resolving bundled text contexts inside the checkpoint (local or Hub)."""
        hub_kwargs = {k: kwargs[k] for k in HUB_KWARGS if k in kwargs}
        if config is None:
            config = PreTrainedConfig.from_pretrained(pretrained_name_or_path, **hub_kwargs)
        bundled = config.text_embeddings_path
        if bundled and not Path(bundled).is_absolute() and not Path(bundled).exists():
            config.text_embeddings_path = str(checkpoint_file(pretrained_name_or_path, bundled, hub_kwargs))
            checkpoint_file(pretrained_name_or_path, EMBEDDINGS_INFO, hub_kwargs)
        return super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)

    @classmethod
    def _load_as_safetensor(cls, model: DecowamPolicy, model_file: str, map_location: str, strict: bool):
        # Stage 1 keeps FastWAM's shape-aware loader (cross-embodiment init from a FastWAM base).
        if model.config.stage == 1:
            return super()._load_as_safetensor(model, model_file, map_location, strict)
        load_stage2_weights(model, model_file, paths_only=model.saves_paths_only)
        return model.to(map_location) if map_location else model

    # ---- batches ------------------------------------------------------------------------------

    def _text_context(self, batch: dict[str, Any], batch_size: int) -> tuple[Tensor, Tensor]:
        if "context" in batch and "context_mask" in batch:
            return batch["context"], batch["context_mask"]
        tasks = batch.get("task")
        if tasks is None:
            raise KeyError("DECOWAM needs a `task` string per sample (or precomputed `context`/`context_mask`).")
        if isinstance(tasks, str):
            tasks = [tasks] * batch_size
        if len(tasks) != batch_size:
            raise ValueError(f"Got {len(tasks)} task strings for a batch of {batch_size}.")
        return self.prompt_contexts(list(tasks))

    def _batch_to_training_sample(self, batch: dict[str, Tensor]) -> dict[str, Tensor]:
        sample = dict(batch)
        if self.latent_cache is not None and "video" not in sample:
            if "index" not in batch:
                raise KeyError("With `latent_cache`, training batches need LeRobot's `index` of each sample.")
            sample["video_latents"], sample["image_is_pad"] = self.latent_cache.lookup(batch["index"])
            # FastWAM validates the clip's shape; a zero-stride stand-in holds no frames.
            height, width = self.config.image_size
            shape = (len(batch["index"]), 3, self.config.model_video_frames, height, width)
            sample["video"] = torch.zeros((), device=sample["video_latents"].device).expand(shape)
        elif "video" not in sample:
            sample["video"] = camera_video(batch, self.config)
            # The video loss skips future frames past the episode's end (LeRobot repeats its last frame).
            sample.setdefault("image_is_pad", future_frame_padding(batch, self.config))
        batch_size = sample["video"].shape[0]
        sample["context"], sample["context_mask"] = self._text_context(batch, batch_size)
        if self.config.proprio_dim is not None and "proprio" not in sample:
            state = sample.get(OBS_STATE)
            if state is None:
                raise KeyError(f"DECOWAM with proprio_dim={self.config.proprio_dim} needs `{OBS_STATE}` in the batch.")
            sample["proprio"] = state.unsqueeze(1) if state.ndim == 2 else state
        return sample

    def _deployment_inputs(self, batch: dict[str, Any]) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """Causal inputs (x0, instruction context, s0) from a live or training-style batch."""
        image = current_frame(batch, self.config)
        context, mask = self._text_context(batch, image.shape[0])
        state = batch.get("proprio", batch.get(OBS_STATE)) if self.config.proprio_dim is not None else None
        if state is not None and state.ndim == 3:
            state = state[:, 0]
        if state is not None and tuple(state.shape) != (image.shape[0], self.config.proprio_dim):
            raise ValueError(
                f"`{OBS_STATE}` must be [B, {self.config.proprio_dim}] (or [B, T, {self.config.proprio_dim}]), "
                f"got {tuple(state.shape)}."
            )
        return image, context, mask, state

    def _sampling_kwargs(self) -> dict[str, Any]:
        return {
            "action_horizon": self.config.action_horizon,
            "num_inference_steps": self.config.num_inference_steps,
            "sigma_shift": self.config.sigma_shift,
            "seed": self.config.inference_seed,
            "rand_device": self.config.rand_device,
            "action_noise_scale": self.config.action_noise_scale,
        }

    # ---- real-time chunking (LeRobot's `lerobot-rollout --inference.type=rtc`) ----------------------

    def supports_rtc(self) -> bool:
        return True

    def init_rtc_processor(self) -> None:
        """Build the RTC processor from `config.rtc_config` (`lerobot-rollout` sets it, then calls this),
        and set which actions LeRobot's queue skips from each new chunk (`rtc_queue.py`)."""
        rtc = self.config.rtc_config
        self.rtc_processor = RTCProcessor(rtc) if rtc is not None and rtc.enabled else None
        self._warned_prefix_limit = False
        if self.rtc_processor is not None:
            if self.config.rtc_skip_executed_only:
                skip_executed_actions_only()
            else:
                lerobot_skips_by_latency()
            if self.config.compile_sampler:
                self._warm_compiled_sampler()

    def placeholder_observation(self) -> dict[str, Any]:
        """A live observation of batch 1 on the policy's device, of the shapes it acts on: black frames,
        a zero state, and an instruction it can embed (its first precomputed one, if it has any)."""
        device = self.config.device
        table = self.prompt_contexts.table
        task = next(iter(table.contexts)) if table is not None and table.contexts else "warm-up"
        batch: dict[str, Any] = {
            key: torch.zeros((1, *feature.shape), device=device) for key, feature in self.config.image_features.items()
        }
        if self.config.proprio_dim is not None:
            batch[OBS_STATE] = torch.zeros(1, self.config.proprio_dim, device=device)
        batch["task"] = [task]
        return batch

    @torch.no_grad()
    def _warm_compiled_sampler(self) -> None:
        """Compile the sampler's denoising step now, on a placeholder observation, for a first chunk
        (nothing to continue) and for every later one (RTC's guidance, or the given actions).

        `torch.compile` compiles a path at its first call (44 s for `tiny` on a 2-core CPU), and
        LeRobot's RTC engine takes the largest chunk latency it has seen as every later chunk's
        inference delay: compiled inside the robot loop, each later chunk would be held to the
        previous one over its whole execution horizon, for the rest of the deployment.
        """
        device = str(self.config.device)
        if device in self._warm_sampler_devices:
            return
        inputs = self._deployment_inputs(self.placeholder_observation())
        # Non-zero: `lerobot-rollout` pads a short leftover with zero rows, which are not continued.
        leftover = torch.ones(self.config.rtc_config.execution_horizon, self.config.action_feature.shape[0])
        continued = self._continuation(leftover.to(device), 1, self.config.rtc_config.execution_horizon, 1)
        seconds = []
        for continuation in ({}, continued):
            started = time.perf_counter()
            self.model.sample_actions(*inputs, **continuation, **self._sampling_kwargs())
            seconds.append(time.perf_counter() - started)
        self._warm_sampler_devices.add(device)
        logger.info(
            "Compiled the action sampler before deployment: %.1f s for a first chunk, %.1f s for a continued one.",
            *seconds,
        )

    def _continuation(
        self,
        prev_chunk_left_over: Tensor | None,
        inference_delay: int | None,
        execution_horizon: int | None,
        batch: int,
    ) -> dict[str, ChunkGuidance | ActionPrefix]:
        """How a new chunk continues the previous one: the sampler's `guidance` (RTC's), or, for a
        model trained with `executed_prefix_max`, the delayed actions given as its `prefix`."""
        if prev_chunk_left_over is None or self.rtc_processor is None:
            return {}  # the first chunk, or RTC off: nothing to continue
        if self.config.executed_prefix_max:
            limit = self.config.executed_prefix_max
            if (inference_delay or 0) > limit and not self._warned_prefix_limit:
                self._warned_prefix_limit = True
                logger.warning(
                    "An inference delay of %d actions exceeds the %d this policy was trained to be given "
                    "(`executed_prefix_max`); each new chunk is given the first %d.",
                    inference_delay, limit, limit,
                )  # fmt: skip
            return {"prefix": ActionPrefix.executed(prev_chunk_left_over, inference_delay or 0, batch, limit)}
        guidance = ChunkGuidance(
            self.rtc_processor,
            prev_chunk_left_over,
            inference_delay or 0,
            execution_horizon,
            tuple(self.config.rtc_unguided_channels),
        )
        return {"guidance": guidance}

    # ---- inference ----------------------------------------------------------------------------

    @torch.no_grad()
    def predict_action_chunk(
        self,
        batch: dict[str, Tensor],
        inference_delay: int | None = None,
        prev_chunk_left_over: Tensor | None = None,
        execution_horizon: int | None = None,
        **_: Any,
    ) -> Tensor:
        """Batched action chunk `[B, action_horizon, action_dim]` (normalized units), causal in (x0, s0, task).

        With RTC on (`config.rtc_config`), `prev_chunk_left_over` (`[T, A]` or `[B, T, A]`, this
        method's own units) are the previous chunk's actions not yet executed, of which
        `inference_delay` run while this chunk is computed; the new chunk continues them.
        """
        self.eval()
        started = time.perf_counter()
        image, context, mask, state = self._deployment_inputs(batch)
        continuation = self._continuation(prev_chunk_left_over, inference_delay, execution_horizon, image.shape[0])
        actions = self.model.sample_actions(image, context, mask, state, **continuation, **self._sampling_kwargs())
        actions = actions.to(device=batch_device(batch), dtype=torch.float32)
        if (wait := self.config.simulated_latency_s - (time.perf_counter() - started)) > 0:
            time.sleep(wait)
        return actions

    @torch.no_grad()
    def predict_video(self, batch: dict[str, Tensor]) -> Tensor:
        """The future RGB frames `[B, T, 3, H, W]` in [0, 1] (T = model frames - 1, 8 for the paper)."""
        frames, _ = self._sample_joint(batch)
        return frames[:, 1:]

    def _sample_joint(self, batch: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
        """(frames `[B, T, 3, H, W]` with the current one first, actions `[B, K, A]`) on the batch's device."""
        self.eval()
        image, context, mask, state = self._deployment_inputs(batch)
        frames, actions = self.model.sample_joint(
            image, context, mask, state, num_video_frames=self.config.model_video_frames, **self._sampling_kwargs()
        )
        device = batch_device(batch)
        return frames.to(device=device), actions.to(device=device, dtype=torch.float32)

    def reset(self) -> None:
        super().reset()
        self.last_predicted_latents = None

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs: Any) -> Tensor:
        """FastWAM's chunked `select_action`; with `save_predicted_video`, chunks come from the joint sampler.

        Its actions equal the action-only sampler's (same noise), so saving the imagined
        video changes what is recorded, not what the robot does; it costs the video denoising.
        """
        if not self.config.save_predicted_video:
            return super().select_action(batch, **kwargs)
        if len(self._action_queue) == 0:
            frames, actions = self._sample_joint(batch)
            steps = self.config.n_action_steps
            self._action_queue.extend(actions[:, :steps].transpose(0, 1))
            self.last_predicted_latents = imagined_timeline(frames, self.config.action_horizon, steps)
        return self._action_queue.popleft()

    @torch.no_grad()
    def decode_predicted_latents(self, predicted: Tensor) -> Tensor:
        """`lerobot-eval`'s hook: a rollout's imagined frames `[B, 3, T, H, W]` as `[T, H, B * W, 3]` uint8."""
        return video_frames(predicted)
