"""Per-frame video metrics of the replay protocol, on pixels in [0, 1].

All functions take predicted and recorded frames of the same shape `[..., C, H, W]`
and return one value per frame, shape `[...]`.
"""

from __future__ import annotations

import torch

# SSIM's stabilising constants for a data range of 1 (Wang et al. 2004: K1 = 0.01, K2 = 0.03).
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2


def frame_mse(predicted: torch.Tensor, recorded: torch.Tensor) -> torch.Tensor:
    """Mean squared pixel error of each frame."""
    return (predicted - recorded).pow(2).mean(dim=(-3, -2, -1))


def psnr(predicted: torch.Tensor, recorded: torch.Tensor, floor: float = 1e-12) -> torch.Tensor:
    """Peak signal-to-noise ratio of each frame in dB (peak 1); `floor` bounds identical frames."""
    return 10.0 * torch.log10(1.0 / frame_mse(predicted, recorded).clamp_min(floor))


def global_ssim(predicted: torch.Tensor, recorded: torch.Tensor) -> torch.Tensor:
    """SSIM with one window spanning the whole frame, per channel, averaged over channels.

    The paper reports this "global" SSIM rather than the sliding-window one: each
    channel's means, variances and covariance are taken over all its pixels.
    """
    x = predicted.flatten(-2).double()
    y = recorded.flatten(-2).double()
    mu_x, mu_y = x.mean(-1), y.mean(-1)
    var_x = x.var(-1, unbiased=False)
    var_y = y.var(-1, unbiased=False)
    cov = ((x - mu_x[..., None]) * (y - mu_y[..., None])).mean(-1)
    ssim = ((2 * mu_x * mu_y + SSIM_C1) * (2 * cov + SSIM_C2)) / (
        (mu_x.pow(2) + mu_y.pow(2) + SSIM_C1) * (var_x + var_y + SSIM_C2)
    )
    return ssim.mean(-1).to(predicted.dtype)
