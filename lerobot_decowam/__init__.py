"""DECOWAM: whole-body world-action model for legged mobile manipulators, as a LeRobot policy."""

from .configuration_decowam import DecowamConfig

__all__ = ["DecowamConfig"]
__version__ = "0.1.0"
