"""Offscreen rendering that stays correct under headless EGL when other render contexts come and go.

robosuite frees a render context (on close, hard reset or garbage collection) while whichever
context happens to be current is bound, which releases the framebuffers of the wrong context
and turns later frames into garbage. `OwnedContext` makes its own GL context current before
every render, read and free.
"""

from __future__ import annotations

import mujoco
import numpy as np
from robosuite.utils.binding_utils import MjRenderContextOffscreen, MjSim
from robosuite.utils.camera_utils import get_real_depth_map

DEPTH_MAX_MM = np.iinfo(np.uint16).max  # farther points (the far plane) saturate here


class OwnedContext(MjRenderContextOffscreen):
    """A robosuite offscreen context that binds its own GL context before each GL call it makes."""

    def render(self, width: int, height: int, camera_id: int | None = None, segmentation: bool = False) -> None:
        self.gl_ctx.make_current()
        super().render(width, height, camera_id=camera_id, segmentation=segmentation)

    def read_pixels(self, width: int, height: int, depth: bool = False, segmentation: bool = False):
        self.gl_ctx.make_current()
        return super().read_pixels(width, height, depth=depth, segmentation=segmentation)

    def update_offscreen_size(self, width: int, height: int) -> None:
        self.gl_ctx.make_current()
        super().update_offscreen_size(width, height)

    def __del__(self) -> None:
        try:
            self.gl_ctx.make_current()
        except Exception:  # the GL context may already be gone at interpreter exit
            return
        self.con.free()


def attach_context(sim: MjSim, device_id: int = -1, fast: bool = True) -> OwnedContext:
    """Create an `OwnedContext` for `sim` (it registers itself as the sim's offscreen context).

    With `fast`, shadows, reflections and the skybox are off: rendering cost is per camera and
    these dominate it on a software renderer.
    """
    ctx = OwnedContext(sim, device_id=device_id)
    if fast:
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            ctx.scn.flags[flag] = 0
    return ctx


def render_rgb(sim: MjSim, camera: str, height: int, width: int) -> np.ndarray:
    """(height, width, 3) uint8 image of `camera`, top row first."""
    return np.ascontiguousarray(sim.render(width=width, height=height, camera_name=camera)[::-1])


def render_rgbd(sim: MjSim, camera: str, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """`camera`'s (height, width, 3) uint8 image and (height, width) uint16 depth in millimetres, one render."""
    rgb, depth = sim.render(width=width, height=height, camera_name=camera, depth=True)
    millimetres = np.round(get_real_depth_map(sim, depth[::-1]) * 1000.0)
    return np.ascontiguousarray(rgb[::-1]), np.clip(millimetres, 0, DEPTH_MAX_MM).astype(np.uint16)
