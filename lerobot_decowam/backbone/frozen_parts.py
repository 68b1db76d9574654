"""Frozen parts of the backbone (Wan VAE, text encoder, tokenizer) for each preset.

FastWAM keeps these out of `model.safetensors`: they are rebuilt at every load.
The `tiny` parts are therefore seeded, so every build (training, reload,
evaluation) yields bit-identical weights without any file or network access.
The `random` parts have the pretrained parts' shapes (Wan2.2-TI2V-5B's VAE, task
contexts as wide as UMT5-XXL's) with seeded random weights: they cost what the
real ones cost, for benchmarks at full size without downloads.
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from lerobot.policies.fastwam.wan import WanVideoVAE38, build_wan_tokenizer, load_pretrained_wan_text_encoder
from lerobot.policies.fastwam.wan.components import WanTextEncoder

TINY_SEED = 20260605
TINY_TEXT_DIM = 64
KINDS = ("tiny", "random", "pretrained")

# Wan2.2-TI2V-5B VAE architecture (diffusers `AutoencoderKLWan`, vae/config.json of the 5B repo).
WAN22_VAE_ARCHITECTURE = {
    "base_dim": 160,
    "decoder_base_dim": 256,
    "z_dim": 48,
    "dim_mult": [1, 2, 4, 4],
    "num_res_blocks": 2,
    "temperal_downsample": [False, True, True],
    "is_residual": True,
    "in_channels": 12,
    "out_channels": 12,
    "patch_size": 2,
    "scale_factor_spatial": 16,
}


class ByteTokenizer:
    """UTF-8 byte tokenizer with the `(ids, mask)` call contract of FastWAM's `WanTokenizer`.

    Needs no vocabulary file: ids are bytes shifted past the pad/eos ids (0, 1).
    """

    pad_id = 0
    eos_id = 1
    vocab_size = 258

    def __init__(self, seq_len: int) -> None:
        self.seq_len = int(seq_len)

    def __call__(
        self, sequence: str | Sequence[str], return_mask: bool = False, add_special_tokens: bool = True, **_: Any
    ):
        texts = [sequence] if isinstance(sequence, str) else list(sequence)
        ids = torch.full((len(texts), self.seq_len), self.pad_id, dtype=torch.long)
        for row, text in enumerate(texts):
            tokens = [byte + 2 for byte in text.encode("utf-8")]
            if add_special_tokens:
                tokens.append(self.eos_id)
            tokens = tokens[: self.seq_len]
            ids[row, : len(tokens)] = torch.tensor(tokens, dtype=torch.long)
        mask = (ids != self.pad_id).long()
        return (ids, mask) if return_mask else ids


def _seeded(build):
    """Run `build()` under a fixed RNG state, leaving the caller's RNG untouched."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(TINY_SEED)
        return build()


def build_tiny_vae(dtype: torch.dtype, device: str) -> WanVideoVAE38:
    """A ~1M-parameter `AutoencoderKLWan` with Wan2.2's 48-channel latent and 16x/4x compression."""
    from diffusers import AutoencoderKLWan

    def build():
        return AutoencoderKLWan(
            base_dim=16,
            z_dim=48,
            dim_mult=[1, 2, 2, 2],
            num_res_blocks=1,
            temperal_downsample=[False, True, True],
            is_residual=True,
            # Wan2.2's patchified VAE folds 2x2 pixels into channels: 3 * 2 * 2 = 12.
            in_channels=12,
            out_channels=12,
            patch_size=2,
            scale_factor_spatial=16,
            latents_mean=[0.0] * 48,
            latents_std=[1.0] * 48,
        )

    return WanVideoVAE38(dtype=dtype, device=device, pretrained=_seeded(build))


def build_random_vae(dtype: torch.dtype, device: str) -> WanVideoVAE38:
    """Wan2.2-TI2V-5B's VAE architecture with seeded random weights (identity latent normalization)."""
    from diffusers import AutoencoderKLWan

    def build():
        return AutoencoderKLWan(**WAN22_VAE_ARCHITECTURE, latents_mean=[0.0] * 48, latents_std=[1.0] * 48)

    return WanVideoVAE38(dtype=dtype, device=device, pretrained=_seeded(build))


def _byte_umt5(d_model: int, d_kv: int, d_ff: int, num_layers: int, dtype: torch.dtype, device: str) -> WanTextEncoder:
    """A seeded UMT5 encoder over `ByteTokenizer` ids (4 heads, 16 relative-position buckets)."""
    from transformers import UMT5Config, UMT5EncoderModel

    def build():
        config = UMT5Config(
            vocab_size=ByteTokenizer.vocab_size,
            d_model=d_model,
            d_kv=d_kv,
            d_ff=d_ff,
            num_layers=num_layers,
            num_heads=4,
            relative_attention_num_buckets=16,
            dropout_rate=0.0,
        )
        return UMT5EncoderModel(config).eval()

    return WanTextEncoder(dtype=dtype, device=device, pretrained=_seeded(build))


def build_random_text_encoder(text_dim: int, dtype: torch.dtype, device: str) -> WanTextEncoder:
    """Random task contexts `text_dim` wide (UMT5-XXL's 4096 at `paper`): one UMT5 layer over byte ids."""
    return _byte_umt5(text_dim, d_kv=64, d_ff=256, num_layers=1, dtype=dtype, device=device)


def build_tiny_text_encoder(dtype: torch.dtype, device: str) -> WanTextEncoder:
    """A 2-layer UMT5 encoder (d_model 64) over `ByteTokenizer` ids."""
    return _byte_umt5(TINY_TEXT_DIM, d_kv=16, d_ff=128, num_layers=2, dtype=dtype, device=device)


def build_vae(kind: str, model_id: str, dtype: torch.dtype, device: str) -> WanVideoVAE38:
    """The frozen VAE: `tiny`, or `pretrained` from `model_id` (a Hub id or a local copy with a `vae/` folder)."""
    if kind == "tiny":
        return build_tiny_vae(dtype, device)
    if kind == "random":
        return build_random_vae(dtype, device)
    if kind == "pretrained":
        from diffusers import AutoencoderKLWan

        # LeRobot's `load_pretrained_wan_vae` always reads the Hub repo; this also accepts a local copy.
        vae = AutoencoderKLWan.from_pretrained(model_id, subfolder="vae", torch_dtype=dtype)
        return WanVideoVAE38(dtype=dtype, device=device, pretrained=vae)
    raise ValueError(f"Unknown `vae_kind` {kind!r}; expected one of {KINDS}.")


def vae_weights_sha256(model_id: str) -> str:
    """sha256 over the files of the `vae/` folder of `model_id` (a local copy, or a Hub id from the cache).

    It pins the latents a model was trained on: every file's name and content hash, in name order.
    """
    root = Path(model_id).expanduser()
    if not root.is_dir():
        from huggingface_hub import snapshot_download

        try:
            root = Path(snapshot_download(repo_id=model_id, allow_patterns=["vae/*"]))
        except Exception as exc:  # invalid id, offline, missing or private repository
            raise FileNotFoundError(
                f"VAE {model_id} is not a local folder and could not be fetched from the Hub ({type(exc).__name__})."
            ) from exc
    files = sorted(p for p in (root / "vae").glob("*") if p.is_file())
    if not files:
        raise FileNotFoundError(f"VAE {model_id} has no files in its vae/ folder; expected a diffusers VAE there.")
    from ..hashing import file_sha256

    listing = "".join(f"{p.name} {file_sha256(p)}\n" for p in files)
    return hashlib.sha256(listing.encode()).hexdigest()


def build_text_encoder(kind: str, model_id: str, dtype: torch.dtype, device: str, text_dim: int) -> WanTextEncoder:
    """The frozen text encoder; `text_dim` is the width the backbone reads (`random` builds it that wide)."""
    if kind == "tiny":
        return build_tiny_text_encoder(dtype, device)
    if kind == "random":
        return build_random_text_encoder(text_dim, dtype, device)
    if kind == "pretrained":
        return load_pretrained_wan_text_encoder(model_id=model_id, torch_dtype=dtype, device=device)
    raise ValueError(f"Unknown `text_encoder_kind` {kind!r}; expected one of {KINDS}.")


def build_tokenizer(kind: str, model_id: str, max_len: int):
    if kind in ("tiny", "random"):
        return ByteTokenizer(seq_len=max_len)
    if kind == "pretrained":
        return build_wan_tokenizer(model_id=model_id, tokenizer_max_len=max_len)
    raise ValueError(f"Unknown `text_encoder_kind` {kind!r}; expected one of {KINDS}.")
