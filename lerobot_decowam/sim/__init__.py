"""Simulated data for DECOWAM: locally recorded demonstrations in LeRobot's simulators."""
