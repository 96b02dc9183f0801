"""Residual RL on top of a base policy (the FT-CDDP expert, or a scripted baseline).

Modules: :mod:`.base_policy` (the interface, over :mod:`expert.policies`' registry),
:mod:`.residual` (the residual action wrapper), :mod:`.envs` (env construction on the seed scheme of
:mod:`dyngrasp_eval.seeds`), :mod:`.runs` (the run folder and its :class:`~training.runs.RunSpec`),
:mod:`.algos` (SB3 algorithms from YAML configs, zero-init, critic burn-in), :mod:`.bc` (Minari demos,
behaviour cloning, DAgger), :mod:`.train`, :mod:`.evaluate`, :mod:`.compare` and :mod:`.cli`.
"""

__all__ = ["ALGOS", "__version__"]
__version__ = "0.1.0"

ALGOS = ("sac", "td3", "ppo", "tqc")
"""Selectable algorithms (``tqc`` needs ``sb3-contrib``). Here, not in :mod:`.algos`, so that the CLI
can list them without importing torch."""
