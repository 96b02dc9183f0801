"""dyngrasp_env: Gymnasium environments on MuJoCo for dynamic catching and grasping.

``import dyngrasp_env`` registers one environment per column of Table I of the paper::

    import gymnasium as gym
    import dyngrasp_env  # noqa: F401
    env = gym.make("dyngrasp/CatchLow-v0")
"""

from gymnasium.envs.registration import register, registry

from dyngrasp_env.tasks import TASKS, get_task

ENV_IDS: dict[str, str] = {t.env_id: t.name for t in TASKS.values()}
"""Registered env id → task name (Table I column)."""


def _register() -> None:
    for env_id, task in ENV_IDS.items():
        if env_id in registry:
            continue
        cls = "CatchEnv" if get_task(task).strategy == "catch" else "GraspEnv"
        register(
            id=env_id,
            entry_point=f"dyngrasp_env.envs:{cls}",
            kwargs={"task": task},
            disable_env_checker=False,
        )


_register()

__all__ = ["ENV_IDS", "TASKS", "get_task"]
