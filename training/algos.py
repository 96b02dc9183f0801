"""SB3 algorithms from YAML configs (after rl-baselines3-zoo's, not in its format: RL Zoo's own files are
``training/configs/zoo/*.yml``), zero-initialised residual actors and critic burn-in with the actor frozen.

Config files ``training/configs/<algo>.yaml`` map an env id (or ``default``) to hyperparameters: the
algorithm's constructor kwargs plus the zoo's ``n_timesteps``, ``policy``, ``n_envs``, ``normalize``
and ``action_noise``, our ``eval`` and ``checkpoint`` settings, and a ``residual`` block (``scale``,
``include_base_action``, ``burn_in_steps``, ``log_std_init`` and ``hyperparams`` that override the
algorithm's kwargs when learning a residual). An env's entry is deep-merged over ``default``.
"""

from __future__ import annotations

import copy
import inspect
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecEnv

from training import ALGOS  # re-exported: training.algos.ALGOS

CONFIG_DIR = Path(__file__).parent / "configs"
_META_KEYS = (
    "n_timesteps",
    "policy",
    "n_envs",
    "normalize",
    "action_noise",
    "residual",
    "eval",
    "checkpoint",
)


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of ``algo`` (``tqc`` from ``sb3_contrib``, imported on demand)."""
    if algo == "sac":
        return SAC
    if algo == "td3":
        return TD3
    if algo == "ppo":
        return PPO
    if algo == "tqc":
        try:
            from sb3_contrib import TQC  # optional: only algo 'tqc' needs sb3-contrib
        except ImportError as e:
            raise RuntimeError("algo 'tqc' needs sb3-contrib: pip install sb3-contrib") from e
        return TQC
    raise ValueError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        out[k] = (
            _deep_merge(out[k], v)
            if isinstance(v, dict) and isinstance(out.get(k), dict)
            else copy.deepcopy(v)
        )
    return out


def load_config(
    algo: str, env_id: str, path: str | Path | None = None, overrides: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The hyperparameters of ``algo`` on ``env_id``: ``default`` ⊕ the env's entry ⊕ ``overrides``."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid: {', '.join(ALGOS)}")
    path = Path(path) if path is not None else CONFIG_DIR / f"{algo}.yaml"
    if not path.is_file():
        raise FileNotFoundError(f"config file {path} not found")
    with open(path) as f:
        table = yaml.safe_load(f) or {}
    if "default" not in table and env_id not in table:
        raise KeyError(f"{path} has neither a 'default' nor a {env_id!r} entry")
    cfg = _deep_merge(table.get("default", {}), table.get(env_id, {}))
    return _deep_merge(cfg, overrides or {})


def algo_kwargs(cfg: dict[str, Any], residual: bool) -> dict[str, Any]:
    """Constructor kwargs of the SB3 class (meta keys removed, residual overrides applied)."""
    kw = {k: copy.deepcopy(v) for k, v in cfg.items() if k not in _META_KEYS}
    if residual:
        kw.update(copy.deepcopy(cfg.get("residual", {}).get("hyperparams", {})))
    for key in ("learning_rate", "buffer_size", "learning_starts", "batch_size", "n_steps"):
        if isinstance(kw.get(key), str):
            kw[key] = float(kw[key]) if key == "learning_rate" else int(float(kw[key]))
    return kw


def check_hyperparameters(algo: str, cfg: dict[str, Any], residual: bool) -> None:
    """Refuse a config entry (or ``--set``) that is neither one of our config keys nor a constructor
    argument of the SB3 class, naming it, before any env or model is built."""
    cls = algo_class(algo)
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return  # the class takes any keyword: SB3 itself is the judge
    bad = sorted(set(algo_kwargs(cfg, residual)) - set(params))
    if bad:
        valid = sorted(set(params) - {"self", "policy", "env"})
        raise ValueError(f"{cls.__name__} has no hyperparameter {', '.join(map(repr, bad))} (from the config "
                         f"or --set); valid: {', '.join(valid)}, and our keys {', '.join(_META_KEYS)}")


def build_model(
    algo: str,
    env: VecEnv,
    cfg: dict[str, Any],
    *,
    residual: bool,
    seed: int,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str = "cpu",
) -> BaseAlgorithm:
    """Construct the SB3 model; a residual one gets a zero action output (see zero_init_action_layer)."""
    cls = algo_class(algo)
    check_hyperparameters(algo, cfg, residual)
    kw = algo_kwargs(cfg, residual)
    noise_cfg = cfg.get("action_noise")
    if residual and "action_noise" in cfg.get("residual", {}):
        noise_cfg = cfg["residual"]["action_noise"]
    if noise_cfg:
        if noise_cfg.get("type", "normal") != "normal":
            raise ValueError(f"unsupported action_noise type {noise_cfg.get('type')!r} (only 'normal')")
        n = env.action_space.shape[0]
        kw["action_noise"] = NormalActionNoise(np.zeros(n), float(noise_cfg["sigma"]) * np.ones(n))
    log_std = cfg.get("residual", {}).get("log_std_init") if residual else None
    if algo == "ppo" and log_std is not None:
        kw.setdefault("policy_kwargs", {})["log_std_init"] = float(log_std)
    try:
        model = cls(
            cfg.get("policy", "MlpPolicy"),
            env,
            seed=seed,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            **kw,
        )
    except TypeError as e:  # a mistyped hyperparameter (the names were checked): SB3's own words
        raise ValueError(f"{cls.__name__} rejects its hyperparameters: {e}") from e
    if residual:
        zero_init_action_layer(model, log_std_init=log_std)
    return model


def action_layer(model: BaseAlgorithm) -> torch.nn.Linear:
    """The output layer that produces the action mean (SAC/TQC ``actor.mu``, TD3 the last Linear of
    ``actor.mu``, PPO ``action_net``)."""
    policy = model.policy
    if hasattr(policy, "action_net"):
        return policy.action_net
    mu = policy.actor.mu
    if isinstance(mu, torch.nn.Linear):
        return mu
    linears = [m for m in mu.modules() if isinstance(m, torch.nn.Linear)]
    return linears[-1]


def zero_init_action_layer(model: BaseAlgorithm, log_std_init: float | None = None) -> None:
    """Zero the weights and bias of the action output layer, so the deterministic action is exactly 0
    (SAC/TQC: tanh(0) = 0, TD3: tanh(0) = 0, PPO: the Gaussian mean 0), whatever the input.

    SAC/TQC: the state-dependent log-std layer is zeroed too, with bias ``log_std_init`` (exploration
    noise of the untrained residual). TD3: the target actor is synchronised.
    """
    with torch.no_grad():
        layer = action_layer(model)
        layer.weight.zero_()
        layer.bias.zero_()
        actor = getattr(model.policy, "actor", None)
        if actor is not None and isinstance(getattr(actor, "log_std", None), torch.nn.Linear):
            actor.log_std.weight.zero_()
            actor.log_std.bias.fill_(0.0 if log_std_init is None else float(log_std_init))
        if getattr(model, "actor_target", None) is not None:
            model.actor_target.load_state_dict(model.actor.state_dict())


def actor_parameters(model: BaseAlgorithm) -> list[torch.nn.Parameter]:
    """Parameters that determine the actions (frozen during the critic burn-in).

    SAC/TQC: the actor and the entropy coefficient; TD3: the actor; PPO: the policy branch of the
    MLP extractor, ``action_net`` and ``log_std`` (the value branch keeps learning).
    """
    policy = model.policy
    if hasattr(policy, "action_net"):
        params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
        if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
            params.append(policy.log_std)
        if not policy.share_features_extractor:
            params += list(policy.pi_features_extractor.parameters())
        return params
    params = list(policy.actor.parameters())
    log_ent = getattr(model, "log_ent_coef", None)
    if isinstance(log_ent, torch.Tensor) and log_ent.requires_grad:
        params.append(log_ent)
    return params


@torch.utils.hooks.unserializable_hook
def _zero_grad(grad: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(grad)


class CriticBurnIn(BaseCallback):
    """Freeze the actor for the first ``burn_in_steps`` env steps while the critic learns the base
    policy's value (Johannink et al. 2019): the actor's gradients are replaced by zeros, so Adam leaves
    its parameters exactly unchanged (zero first and second moments give a zero step)."""

    def __init__(self, burn_in_steps: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.burn_in_steps = int(burn_in_steps)
        self._handles: list[Any] = []

    @property
    def active(self) -> bool:
        return bool(self._handles)

    def _on_training_start(self) -> None:
        if self.model.num_timesteps < self.burn_in_steps and not self._handles:
            self._handles = [p.register_hook(_zero_grad) for p in actor_parameters(self.model)]
            self.logger.record("train/actor_frozen", 1)

    def _on_step(self) -> bool:
        if self._handles and self.num_timesteps >= self.burn_in_steps:
            self._release()
            if self.verbose:
                print(f"critic burn-in done at {self.num_timesteps} steps: actor unfrozen")
        return True

    def _on_training_end(self) -> None:
        self._release()

    def _release(self) -> None:
        for h in self._handles:
            h.remove()
        self._handles = []
        self.logger.record("train/actor_frozen", 0)
