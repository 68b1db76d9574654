"""DECOWAM: whole-body world-action model for legged mobile manipulators, as a LeRobot policy.

Importing `lerobot_decowam.configuration_decowam` registers the `decowam` policy
type; LeRobot's plugin discovery does so through `lerobot_policy_decowam`. The
package itself imports nothing heavy, so the converter starts fast.
"""

__version__ = "0.1.0"


def __getattr__(name: str):
    if name == "DecowamConfig":
        from .configuration_decowam import DecowamConfig

        return DecowamConfig
    if name == "DecowamPolicy":
        from .modeling_decowam import DecowamPolicy

        return DecowamPolicy
    raise AttributeError(name)
