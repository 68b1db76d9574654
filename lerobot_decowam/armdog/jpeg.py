"""JPEG camera samples of a raw episode as RGB arrays."""

from __future__ import annotations

import cv2
import numpy as np

from .rejection import Rejected


def decode_jpeg(blob: np.ndarray, path: str, index: int, swap_channels: bool = False) -> np.ndarray:
    """Decode one JPEG sample to (H, W, 3) uint8 in the file's channel order, or reversed with `swap_channels`.

    cv2 decodes to the reverse of the file's order; `cvtColor` reorders in one pass (a
    reversed view plus a contiguous copy costs more than the decoding itself).
    """
    img = cv2.imdecode(np.asarray(blob, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise Rejected("unreadable", f"frame {index} of /{path}/rgb is not a decodable JPEG.")
    return img if swap_channels else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
