"""Environment classes: :class:`CatchEnv` (strategy I) and :class:`GraspEnv` (strategy II)."""

from dyngrasp_env.envs.catch import CatchEnv
from dyngrasp_env.envs.grasp import GraspEnv

__all__ = ["CatchEnv", "GraspEnv"]
