"""bearing-slam environments: a pymunk indoor world seen through a pyrender camera strip.

Importing this package registers ``BearingSlam/<Name>-v0`` for every built-in scenario
(Corridor, Office, Loop, Hall, SymmetricRoom) and ``BearingSlam/Custom-v0``.
"""

from envs.bearing_slam_env import BearingSlamEnv
from envs.camera import CameraModel, wrap_angle
from envs.registration import CUSTOM_ID, env_id, register_envs, registered_ids

register_envs()

__all__ = ["BearingSlamEnv", "CameraModel", "wrap_angle", "CUSTOM_ID", "env_id", "register_envs", "registered_ids"]
