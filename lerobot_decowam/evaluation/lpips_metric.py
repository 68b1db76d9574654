"""LPIPS, the paper's fourth video metric, when its pretrained weights are on disk.

LPIPS (AlexNet variant) needs two sets of weights: its linear calibration layers, which the
`lpips` package ships, and AlexNet's ImageNet weights, which torchvision downloads into the
torch hub cache on first use. Where that file is absent (an offline machine) LPIPS is
reported as unavailable with the reason, never computed from random features or given as 0.
"""

from __future__ import annotations

from pathlib import Path

import torch

# torchvision's AlexNet_Weights.IMAGENET1K_V1, which `lpips.LPIPS(net="alex")` loads.
ALEXNET_FILE = "alexnet-owt-7be5be79.pth"


def alexnet_weights_path() -> Path:
    return Path(torch.hub.get_dir()) / "checkpoints" / ALEXNET_FILE


def load_lpips() -> tuple[torch.nn.Module | None, str | None]:
    """(the LPIPS module, None), or (None, why it is unavailable)."""
    try:
        import lpips
    except ImportError:
        return None, "the `lpips` package is not installed (pip install lpips)"
    weights = alexnet_weights_path()
    if not weights.is_file():
        return None, f"AlexNet's pretrained weights are not on disk (expected at {weights})"
    model = lpips.LPIPS(net="alex", verbose=False).eval()
    return model.requires_grad_(False), None


@torch.no_grad()
def lpips_distance(model: torch.nn.Module, predicted: torch.Tensor, recorded: torch.Tensor) -> torch.Tensor:
    """LPIPS of each frame: `[..., 3, H, W]` pairs in [0, 1] -> `[...]`."""
    shape = predicted.shape[:-3]
    x = predicted.reshape(-1, *predicted.shape[-3:]).float() * 2 - 1
    y = recorded.reshape(-1, *recorded.shape[-3:]).float() * 2 - 1
    device = next(model.parameters()).device
    return model(x.to(device), y.to(device)).reshape(shape).to(predicted.device)
