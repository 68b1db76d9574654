"""Configuration of the DECOWAM policy: FastWAM's configuration plus the Stage-2 paths."""

from __future__ import annotations

import functools
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from lerobot.configs import FeatureType, PolicyFeature, PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig
from lerobot.policies.fastwam.configuration_fastwam import WAN22_DIFFUSERS_MODEL_ID, WAN_T5_TOKENIZER_ID, FastWAMConfig
from lerobot.policies.rtc.configuration_rtc import RTCConfig
from lerobot.utils.constants import OBS_STATE

from .cameras import is_camera_key
from .interface import INTERFACE_FIELDS, Interface, interface_from_dataset, interface_from_features
from .optimizer import FusedAdamWConfig
from .presets import get_preset

# The sides every encoded frame needs: the sampler's check (`DecowamWorldModel._prepare`).
VAE_FRAME_MULTIPLE = 16

logger = logging.getLogger(__name__)


class DecowamConfigError(Exception):
    """A configuration mistake, stated in one sentence.

    Not a `ValueError`: LeRobot's argument parser (draccus) replaces a `ValueError` or `TypeError`
    raised while it builds a config with "Couldn't instantiate class DecowamConfig using the given
    arguments", so `lerobot-train` and `lerobot-eval` would hide the sentence; the message of any
    other exception reaches their command line.
    """


def _config_errors[Method: Callable[..., Any]](method: Method) -> Method:
    """Re-raise the `ValueError`s of `method` (DECOWAM's checks and FastWAM's) as `DecowamConfigError`."""

    @functools.wraps(method)
    def checked(*args, **kwargs):
        try:
            return method(*args, **kwargs)
        except ValueError as exc:
            raise DecowamConfigError(str(exc)) from None

    return checked  # type: ignore[return-value]


@PreTrainedConfig.register_subclass("decowam")
@dataclass
class DecowamConfig(FastWAMConfig):
    """DECOWAM: a FastWAM backbone plus four Stage-2 paths (see the paper's Method section).

    The interface (widths, arm and base channels) comes from the training dataset
    (`interface.py`); ARMDOG data gives the paper's: 14-D state/action with the arm
    and gripper in `arm_indices` [0:7], base velocity (vx, vy, wz) in `base_indices`
    [7:10] and padding in [10:14]. K=48 actions at 15 Hz with 8 future frames plus
    the current one (49 dataset frames subsampled every 6th); 320x384 images.

    Other fields left `None` are filled from `preset` (`paper`, `tiny`, `small`); see
    `presets.py`. Stage 1 trains the whole backbone with the paths off. Stage 2
    loads the Stage-1 checkpoint named by `backbone_path`, freezes all of it and
    trains only the enabled paths. An embodiment without base channels (none named
    `base_vx`, `base_vy`, `base_wz`) gets `base_indices=[]`, which turns off the
    base/arm factorization and the ego-motion token.
    """

    preset: str = "paper"
    stage: int = 1
    backbone_path: str | None = None
    backbone_revision: str | None = None
    # Filled when Stage 2 first loads its backbone; every later load must match it.
    backbone_sha256: str | None = None
    # True for a self-contained export: the backbone weights live in this checkpoint.
    backbone_embedded: bool = False
    # Stage 2 normalizes state and action with the statistics the frozen backbone was trained with
    # ("backbone"), or with the new dataset's ("dataset": a backbone from another embodiment).
    stage2_normalization: str = "backbone"

    # The embodiment's interface. Left `None`, each comes from the training dataset (`interface.py`):
    # the widths of `action` and `observation.state`, and the channel roles from the action's names
    # (base velocity `base_vx`, `base_vy`, `base_wz`; the other named channels are the arm's). Without
    # a dataset they are ARMDOG's. `proprio_dim=0` leaves a dataset's state out, which `use_state`
    # then records: saved as `proprio_dim: null`, the width alone would be the dataset's again.
    action_dim: int | None = None
    proprio_dim: int | None = None
    use_state: bool = True
    action_horizon: int = 48
    n_action_steps: int = 48
    num_video_frames: int = 49
    action_video_freq_ratio: int = 6
    arm_indices: list[int] | None = None
    base_indices: list[int] | None = None
    # The model's action and state widths where a backbone fixes them wider than the data (LeRobot
    # pi0's `max_action_dim` and `max_state_dim`). Narrower data is zero-padded to them inside the
    # model, after normalization; the action loss skips the padding and the samplers hold it at
    # zero, so the data's width is kept everywhere outside the backbone. Left `None`: the data's
    # widths in Stage 1, the backbone's in Stage 2.
    max_action_dim: int | None = None
    max_state_dim: int | None = None
    # State channels the backbone never reads: set to 0 after normalization (the dataset's mean) in
    # training and at deployment; the Stage-2 paths still read the whole s0. A policy that sees the
    # measured base velocity can predict the commanded one from it and learns little from its
    # cameras (behaviour cloning's copycat problem): ARMDOG's base channels are [7, 8, 9].
    hidden_state_indices: list[int] = field(default_factory=list)
    # Training only: the fraction of samples whose whole state the backbone does not see (set to 0),
    # so that it also learns to act from its cameras alone.
    state_dropout: float = 0.0

    # Each camera's frames encoded by the VAE on their own, their latents then placed side by side as
    # the joint frame's would be. Encoding the side-by-side frame instead lets the VAE's receptive
    # field carry one camera into the latent columns of its neighbour (at the `tiny` preset's 64x64
    # cameras, a whole latent column of four).
    encode_cameras_separately: bool = False

    # Filled from the preset when left unset.
    image_size: tuple[int, int] | None = None
    tokenizer_max_len: int | None = None
    prompt_template: str | None = None
    torch_dtype: str | None = None
    base_model_id: str | None = None
    vae_kind: str | None = None
    text_encoder_kind: str | None = None
    # Hub ids or local copies of the paper preset's frozen parts.
    vae_model_id: str = WAN22_DIFFUSERS_MODEL_ID
    # With `vae_kind=pretrained`: the VAE files' hash, recorded at the first build and verified at every later one.
    vae_sha256: str | None = None
    tokenizer_model_id: str = WAN_T5_TOKENIZER_ID
    text_encoder_model_id: str = WAN22_DIFFUSERS_MODEL_ID
    # Precomputed per-task text contexts (a converted dataset's `meta/armdog/text_embeddings.safetensors`).
    text_embeddings_path: str | None = None
    # Training only: VAE latents of the dataset computed once (`decowam-cache-latents`); samples then load
    # only their current camera frame. Not saved with checkpoints.
    latent_cache: str | None = None
    # `lerobot-eval` then writes the imagined future beside each rollout (`pred_episode_*.mp4`); acting
    # also denoises the video tokens, at their cost, with unchanged actions.
    save_predicted_video: bool = False
    # Real-time chunking (`lerobot-rollout --inference.type=rtc` sets it): each new chunk is guided
    # toward the previous chunk's actions that are still executing (`action_guidance.py`).
    rtc_config: RTCConfig | None = None
    # With RTC, each new chunk skips only the actions the robot executed while it was computed, none
    # for the first chunk of an episode; False keeps LeRobot 0.6.1's `ceil(latency x fps)` (`rtc_queue.py`).
    rtc_skip_executed_only: bool = True
    # Action channels RTC leaves to the policy, unguided: each new chunk plans them afresh, e.g.
    # ARMDOG's base velocity [7, 8, 9], which a policy with `hidden_state_indices` does not observe.
    rtc_unguided_channels: list[int] = field(default_factory=list)
    # Training-time action conditioning (`executed_prefix.py`): each training chunk's first
    # d ~ U{0..executed_prefix_max} actions are given to the action expert clean and left out of the
    # loss, so the policy learns to continue actions already executed. A checkpoint trained so is
    # deployed with RTC by giving it the delayed actions of the previous chunk the same way (at most
    # this many), instead of LeRobot's guidance. 0: off. Each stage trains with its own value: set it
    # for Stage 2 as well as for the Stage 1 its backbone comes from.
    executed_prefix_max: int = 0
    # Compile each denoising step of the action sampler with `torch.compile` (at the first chunk).
    compile_sampler: bool = False
    compile_backend: str = "inductor"
    compile_mode: str = "default"
    # Deployment rehearsal: `predict_action_chunk` returns no sooner than this many seconds after it
    # was called, to drive a simulated robot at a larger model's latency (the paper's 1.3 s per chunk).
    simulated_latency_s: float = 0.0
    # Scale of the Gaussian noise each action chunk is denoised from (1 = the training distribution's).
    # Below 1 the sampler draws nearer the flow's most likely chunk and consecutive chunks differ less;
    # 0 makes it deterministic given the observation.
    action_noise_scale: float = 1.0

    # The learning-rate schedule (LeRobot pi0's fields and schedule). Left `None`, FastWAM's constant
    # `optimizer_lr`. Set, a cosine from `optimizer_lr` at step 0 to `scheduler_decay_lr` at step
    # `scheduler_decay_steps`, then constant, with its first `scheduler_warmup_steps` replaced by a
    # linear warm-up; a run shorter than `scheduler_decay_steps` scales both to its length.
    scheduler_decay_steps: int | None = None
    scheduler_warmup_steps: int = 0
    scheduler_decay_lr: float = 3.0e-6
    # AdamW's fused kernel (`optimizer.py`): the same update as FastWAM's unfused AdamW, in one pass.
    optimizer_fused: bool = True

    # Stage-2 path switches (the paper's ablation rows).
    use_adapters: bool = True
    use_future_bottleneck: bool = True
    use_base_arm: bool = True
    use_ego_motion: bool = True

    # Path sizes. The small MLP widths are chosen so the paper preset's Stage-2
    # footprint matches the paper's 25.95M trainable parameters (see README).
    adapter_dim: int = 128
    future_latent_dim: int = 64
    future_hidden_dim: int = 512
    factor_dim: int = 16
    factor_hidden_dim: int = 320
    factor_head_hidden_dim: int = 300

    # Path gains: eta_q, eta_ba, beta, and the gradient-reversal scale.
    future_context_scale: float = 1.0
    base_arm_context_scale: float = 1.0
    ego_motion_scale: float = 1.0
    gradient_reversal_scale: float = 1.0

    # Loss weights: L = l_v L_video + l_a L_action + g_q l_q L_q + g_ba l_ba L_disent.
    lambda_q: float = 0.2
    lambda_ba: float = 0.1
    gamma_q: float = 1.0
    gamma_ba: float = 1.0
    q_lambda_act: float = 1.0
    q_lambda_dist: float = 1.0
    q_lambda_geom: float = 1.0

    @_config_errors
    def __post_init__(self) -> None:
        # Until a dataset is declared, the interface fields left unset take provisional values.
        self._from_dataset = {name for name in INTERFACE_FIELDS if getattr(self, name) is None}
        if self.proprio_dim == 0:
            self.use_state = False
        if not self.use_state:
            self.proprio_dim = None
            self._from_dataset.discard("proprio_dim")
        provisional = interface_from_features(self.input_features, self.output_features)
        for name in self._from_dataset:
            setattr(self, name, getattr(provisional, name))
        preset = get_preset(self.preset, self.action_dim)
        if self.image_size is None:
            self.image_size = preset.image_size
        if self.tokenizer_max_len is None:
            self.tokenizer_max_len = preset.tokenizer_max_len
        if self.prompt_template is None:
            self.prompt_template = preset.prompt_template
        if self.torch_dtype is None:
            self.torch_dtype = preset.torch_dtype
        if self.vae_kind is None:
            self.vae_kind = preset.vae
        if self.text_encoder_kind is None:
            self.text_encoder_kind = preset.text_encoder
        self.video_dit_config = self._expert_config("video_dit_config", preset.video_dit)
        self.action_dit_config = self._expert_config("action_dit_config", preset.action_dit)
        self._size_experts()
        # Only Stage 1 initialises from the public FastWAM base; Stage 2 loads `backbone_path`.
        if self.base_model_id is None and self.stage == 1 and self.pretrained_path is None:
            self.base_model_id = preset.base_model_id
        self.arm_indices = [int(i) for i in self.arm_indices]
        self.base_indices = [int(i) for i in self.base_indices]
        self.hidden_state_indices = [int(i) for i in self.hidden_state_indices]
        self.rtc_unguided_channels = [int(i) for i in self.rtc_unguided_channels]
        unguided = self.rtc_unguided_channels
        if any(i < 0 for i in unguided) or len(set(unguided)) != len(unguided):
            raise ValueError(f"`rtc_unguided_channels` {unguided} must be distinct action channels >= 0.")
        self._validate_schedule()
        if not 0 <= self.executed_prefix_max < self.action_horizon:
            raise ValueError(
                f"`executed_prefix_max` must be in [0, action_horizon={self.action_horizon}), "
                f"got {self.executed_prefix_max}: a chunk needs at least one action to plan."
            )
        if self.text_embeddings_path is not None:
            # Precomputed contexts replace the text encoder, which is then not loaded at all.
            self.load_text_encoder = False
        super().__post_init__()

    @_config_errors
    def set_dataset_feature_metadata(self, dataset_features: dict[str, Any]) -> None:
        """Declare the dataset's cameras (`observation.image` or `observation.images.*`) side by side.

        Each camera is resized to `image_size[0] x image_size[1] / num_cameras` by the model. The
        interface fields left unset take the dataset's values here (logged once).
        """
        if self._from_dataset:
            self._adopt_interface(interface_from_dataset(dataset_features))
        cameras = sorted(
            key
            for key, feature in dataset_features.items()
            if is_camera_key(key) and feature.get("dtype") in ("video", "image")
        )
        if not cameras:
            raise ValueError(
                "DECOWAM needs at least one camera feature (`observation.image` or `observation.images.*`)."
            )
        height, width = self.image_size
        inputs = {
            key: PolicyFeature(type=FeatureType.VISUAL, shape=(3, height, width // len(cameras))) for key in cameras
        }
        if self.proprio_dim is not None:
            if OBS_STATE not in dataset_features:
                raise ValueError(f"proprio_dim={self.proprio_dim} needs `{OBS_STATE}` in the dataset.")
            inputs[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=tuple(dataset_features[OBS_STATE]["shape"]))
        self.input_features = inputs
        self.validate_features()

    def _adopt_interface(self, found: Interface) -> None:
        for name in sorted(self._from_dataset):
            setattr(self, name, getattr(found, name))
        if "action_dim" in self._from_dataset:
            # The preset sized the experts for the provisional width; the dataset's replaces it.
            self._size_experts()
        self._from_dataset = set()
        logger.info("DECOWAM interface: %s.", found.describe(self))

    @property
    def model_action_dim(self) -> int:
        """The backbone's action width: `max_action_dim`, or the data's."""
        return self.max_action_dim if self.max_action_dim is not None else self.action_dim

    @property
    def model_state_dim(self) -> int | None:
        """The backbone's state width (`None` without a state input): `max_state_dim`, or the data's."""
        if self.proprio_dim is None:
            return None
        return self.max_state_dim if self.max_state_dim is not None else self.proprio_dim

    def _expert_config(self, name: str, preset: dict[str, Any]) -> dict[str, Any]:
        """The preset's expert config with the keys the user set (`--policy.video_dit_config=
        '{"patch_size": [1, 1, 1]}'`); a saved config is complete, so a checkpoint reloads as saved."""
        given = getattr(self, name) or {}
        unknown = sorted(set(given) - set(preset))
        if unknown:
            raise ValueError(f"`{name}` has no keys {unknown}; the `{self.preset}` preset's are {sorted(preset)}.")
        return {**preset, **given}

    def _size_experts(self) -> None:
        for dit in (self.video_dit_config, self.action_dit_config):
            if "action_dim" in dit:
                dit["action_dim"] = self.model_action_dim

    @_config_errors
    def adopt_backbone_widths(self, backbone_config: dict[str, Any]) -> None:
        """Stage 2: size the model as the backbone (`config.json` of a DECOWAM or FastWAM checkpoint).

        Data narrower than the backbone is padded to it; wider data, or widths that contradict
        the backbone's, are one sentence each.
        """
        action = int((backbone_config.get("action_dit_config") or {}).get("action_dim", backbone_config["action_dim"]))
        state = backbone_config.get("max_state_dim") or backbone_config.get("proprio_dim")
        if (state is None) != (self.proprio_dim is None):
            theirs = "no state" if state is None else f"a {state}-D state"
            ours = "none" if self.proprio_dim is None else f"a {self.proprio_dim}-D one"
            raise ValueError(
                f"The backbone reads {theirs} but this config gives it {ours}; a frozen backbone needs the inputs "
                "it was trained with (`proprio_dim=0` leaves a dataset's state out)."
            )
        for name, theirs in (("max_action_dim", action), ("max_state_dim", state)):
            ours = getattr(self, name)
            if ours is not None and ours != theirs:
                raise ValueError(f"`{name}`={ours}, but the backbone's is {theirs}; Stage 2 keeps the backbone's.")
        self.max_action_dim = action
        self.max_state_dim = None if state is None else int(state)
        self._size_experts()
        self._validate_widths()
        if self.action_dim < action or (self.proprio_dim or 0) < (self.max_state_dim or 0):
            logger.info(
                "DECOWAM: the data's %d-D action and %s state are zero-padded to the backbone's %d-D and %s.",
                self.action_dim, f"{self.proprio_dim}-D" if self.proprio_dim else "no",
                action, f"{state}-D" if state else "none",
            )  # fmt: skip

    @_config_errors
    def validate_features(self) -> None:
        super().validate_features()
        if self.stage not in (1, 2):
            raise ValueError(f"`stage` must be 1 or 2, got {self.stage}.")
        if self.stage == 2 and not self.backbone_path and not self.backbone_embedded:
            raise ValueError(
                "`stage=2` needs `backbone_path`: a Stage-1 checkpoint directory or Hub id "
                "(a DECOWAM Stage-1 or a LeRobot `fastwam` checkpoint)."
            )
        if self.stage2_normalization not in ("backbone", "dataset"):
            raise ValueError(
                f"`stage2_normalization` must be 'backbone' or 'dataset', got {self.stage2_normalization!r}."
            )
        mask_mode = self.video_dit_config.get("video_attention_mask_mode")
        if mask_mode != "first_frame_causal":
            raise ValueError(
                f"DECOWAM needs `video_attention_mask_mode: first_frame_causal`, got {mask_mode!r}: the action "
                "tokens read the first frame's tokens, which must not attend to future frames, and the cached "
                "action sampler prefills them alone."
            )
        if self.simulated_latency_s < 0:
            raise ValueError(f"`simulated_latency_s` must be >= 0 seconds, got {self.simulated_latency_s}.")
        if not 0 <= self.action_noise_scale <= 1:
            raise ValueError(f"`action_noise_scale` must be in [0, 1], got {self.action_noise_scale}.")
        if self.video_dit_config.get("action_conditioned", False):
            raise ValueError("DECOWAM's video expert is not action-conditioned; set `action_conditioned: false`.")
        self._validate_widths()
        self._validate_channel_roles()
        self._validate_state_hiding()
        self._validate_camera_encoding()

    def _validate_schedule(self) -> None:
        if self.scheduler_decay_steps is None:
            return
        if not 0 <= self.scheduler_warmup_steps < self.scheduler_decay_steps:
            raise ValueError(
                f"`scheduler_warmup_steps` ({self.scheduler_warmup_steps}) must be at least 0 and below "
                f"`scheduler_decay_steps` ({self.scheduler_decay_steps}): the warm-up is part of the schedule."
            )
        if not 0 <= self.scheduler_decay_lr <= self.optimizer_lr:
            raise ValueError(
                f"`scheduler_decay_lr` ({self.scheduler_decay_lr}) must lie between 0 and `optimizer_lr` "
                f"({self.optimizer_lr}): the schedule decays from `optimizer_lr` to it."
            )

    def get_optimizer_preset(self) -> AdamWConfig:
        optimizer = FusedAdamWConfig if self.optimizer_fused else AdamWConfig
        return optimizer(lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay)

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig | None:
        if self.scheduler_decay_steps is None:
            return None
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )

    def _validate_widths(self) -> None:
        if self.max_action_dim is not None and self.max_action_dim < self.action_dim:
            raise ValueError(
                f"The data's {self.action_dim}-D action does not fit `max_action_dim`={self.max_action_dim}; "
                "the model may be wider than the data, never narrower."
            )
        if self.max_state_dim is not None and self.proprio_dim is not None and self.max_state_dim < self.proprio_dim:
            raise ValueError(
                f"The data's {self.proprio_dim}-D state does not fit `max_state_dim`={self.max_state_dim}; "
                "the model may be wider than the data, never narrower."
            )

    def _validate_channel_roles(self) -> None:
        for name in ("arm_indices", "base_indices"):
            indices = getattr(self, name)
            out_of_range = [i for i in indices if not 0 <= i < self.action_dim]
            if out_of_range:
                raise ValueError(
                    f"`{name}` {indices} has indices {out_of_range} outside the action's 0..{self.action_dim - 1}; "
                    "an embodiment without a mobile base sets `base_indices=[]`."
                )
            if len(set(indices)) != len(indices):
                raise ValueError(f"`{name}` {indices} repeats a channel.")
        overlap = sorted(set(self.arm_indices) & set(self.base_indices))
        if overlap:
            raise ValueError(f"`arm_indices` and `base_indices` share channels {overlap}; each channel has one role.")
        if self.base_indices and self.proprio_dim is None:
            raise ValueError("`base_indices` needs `observation.state` (`proprio_dim`): s0 carries the base velocity.")
        if self.base_indices and self.proprio_dim is not None and max(self.base_indices) >= self.proprio_dim:
            raise ValueError(
                f"`base_indices` {self.base_indices} must index the state too (proprio_dim={self.proprio_dim})."
            )

    def _validate_state_hiding(self) -> None:
        if not 0 <= self.state_dropout < 1:
            raise ValueError(f"`state_dropout` must be in [0, 1), got {self.state_dropout}.")
        hidden = self.hidden_state_indices
        if not hidden and not self.state_dropout:
            return
        if self.proprio_dim is None:
            raise ValueError(
                "`hidden_state_indices` and `state_dropout` hide parts of `observation.state`, which this config "
                "leaves out (`proprio_dim=0`)."
            )
        out_of_range = [i for i in hidden if not 0 <= i < self.proprio_dim]
        if out_of_range:
            raise ValueError(
                f"`hidden_state_indices` {hidden} has indices {out_of_range} outside the state's "
                f"0..{self.proprio_dim - 1}."
            )
        if len(set(hidden)) != len(hidden):
            raise ValueError(f"`hidden_state_indices` {hidden} repeats a channel.")
        if len(hidden) == self.proprio_dim:
            raise ValueError(
                f"`hidden_state_indices` {hidden} hides the whole state; leave it out with `proprio_dim=0` instead."
            )

    def _validate_camera_encoding(self) -> None:
        cameras = len(self.image_features)
        if not self.encode_cameras_separately or cameras < 2:
            return
        width = int(self.image_size[1]) // cameras
        if width % VAE_FRAME_MULTIPLE:
            raise ValueError(
                f"`encode_cameras_separately` encodes each of the {cameras} cameras at {width} pixels wide "
                f"(`image_size` {list(self.image_size)}), which must be a multiple of {VAE_FRAME_MULTIPLE}."
            )

    @property
    def camera_views(self) -> int:
        """How many camera frames the VAE encodes apart in each side-by-side frame (1: the whole frame)."""
        return len(self.image_features) if self.encode_cameras_separately and self.image_features else 1

    @property
    def observation_delta_indices(self) -> list[int] | None:
        # With cached latents the future frames are not decoded at all: only the current one is loaded.
        return None if self.latent_cache else super().observation_delta_indices

    @property
    def has_base(self) -> bool:
        return bool(self.base_indices)

    def active_paths(self) -> dict[str, bool]:
        """Which Stage-2 paths this configuration builds; all off in Stage 1."""
        stage2 = self.stage == 2
        paths = {
            "adapters": stage2 and self.use_adapters,
            "future_bottleneck": stage2 and self.use_future_bottleneck and self.proprio_dim is not None,
            "base_arm": stage2 and self.use_base_arm and self.has_base and bool(self.arm_indices),
            "ego_motion": stage2 and self.use_ego_motion and self.has_base,
        }
        return paths
