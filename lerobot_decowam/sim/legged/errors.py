"""The error of a mistaken simulator option."""


class SimOptionError(Exception):
    """A mistaken `--env.*` option of `armdog_sim`, stated in one sentence.

    Not a `ValueError`: LeRobot's argument parser (draccus) replaces a `ValueError` raised while it
    builds a config with "Couldn't instantiate class ...", which would hide the sentence.
    """
