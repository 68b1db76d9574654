"""The four Stage-2 paths of DECOWAM, each a small module with its loss beside it."""

from .adapters import ResidualAdapter, VideoAdapters
from .base_arm import BaseArmFactorization, GradientReversal, pooled_context
from .conditioning import Conditioning, DecowamPaths
from .ego_motion import EgoMotionToken
from .future_bottleneck import FutureBottleneck, geometry_loss, latent_summary

__all__ = [
    "BaseArmFactorization",
    "Conditioning",
    "DecowamPaths",
    "EgoMotionToken",
    "FutureBottleneck",
    "GradientReversal",
    "ResidualAdapter",
    "VideoAdapters",
    "pooled_context",
    "geometry_loss",
    "latent_summary",
]
