"""Camera frame access: JPEG decoding, colour order, resizing and block-wise sequential reads.

Frames are read one at a time when the dataset stores one frame per chunk (or is contiguous),
else in small blocks of consecutive indices, so memory stays bounded by the block size
whatever the episode length and only the frames the grid shows are read from one-frame chunks.
"""

from __future__ import annotations

import cv2
import numpy as np

from .jpeg import decode_jpeg
from .rejection import Rejected
from .schema import CameraStream

BLOCK = 32


class FrameReader:
    """Sequential reader of one camera's frames as (H, W, 3) uint8 RGB at the output size.

    `get(i)` must be called with non-decreasing indices; the last block stays cached so a
    held frame costs nothing.
    """

    def __init__(self, cam: CameraStream, out_shape: tuple[int, int] | None, depth: bool = False):
        self.cam = cam
        self.path = f"camera/{cam.name}"
        self.out_shape = out_shape
        self.ds = cam.depth if depth else cam.rgb
        self.depth = depth
        self._start = -1
        self._block: list[np.ndarray] | np.ndarray | None = None
        self._last = (-1, None)
        chunks = self.ds.chunks
        self._per_frame = chunks is None or chunks[0] == 1

    def _load(self, i: int) -> None:
        stop = min(i + (1 if self._per_frame else BLOCK), self.ds.shape[0])
        try:
            self._block = self.ds[i:stop]
        except Exception as exc:  # truncated chunk data fails only when read
            raise Rejected("unreadable", f"frames {i}-{stop - 1} of /{self.path} cannot be read ({exc}).") from exc
        self._start = i

    def _raw(self, i: int) -> np.ndarray:
        if self._block is None or not (self._start <= i < self._start + len(self._block)):
            self._load(i)
        return self._block[i - self._start]

    def get(self, i: int) -> np.ndarray:
        if self._last[0] == i:
            return self._last[1]
        raw = self._raw(i)
        bgr = not self.depth and self.cam.color_order == "bgr"
        if not self.depth and self.cam.encoding == "jpeg":
            img = decode_jpeg(raw, self.path, i, swap_channels=bgr)
        else:
            img = np.asarray(raw)
            if bgr:
                img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        if self.out_shape is not None and tuple(img.shape[:2]) != tuple(self.out_shape):
            h, w = self.out_shape
            interp = cv2.INTER_NEAREST if self.depth else cv2.INTER_AREA
            img = cv2.resize(img, (w, h), interpolation=interp)
        img = np.ascontiguousarray(img)
        if self.depth:
            img = img[..., None]
        self._last = (i, img)
        return img


def repeated_frames(cam: CameraStream) -> np.ndarray:
    """(N,) bool: frame i is byte-identical to frame i - 1 (a frozen camera), read block by block."""
    n = cam.rgb.shape[0]
    same = np.zeros(n, dtype=bool)
    prev = None
    for start in range(0, n, BLOCK):
        try:
            block = cam.rgb[start : start + BLOCK]
        except Exception as exc:
            raise Rejected(
                "unreadable", f"frames from {start} of /camera/{cam.name}/rgb cannot be read ({exc})."
            ) from exc
        for j, frame in enumerate(block):
            frame = np.asarray(frame)
            if prev is not None and frame.shape == prev.shape and np.array_equal(frame, prev):
                same[start + j] = True
            prev = frame
    return same
