"""Minari demonstration datasets, behaviour cloning into an SB3 policy, and DAgger with the base policy
(the expert) as labeller. Our own short torch loops: ``imitation`` does not install beside
gymnasium 1.4 / SB3 2.9.

BC regresses the policy's deterministic action (SAC/TQC/TD3: the squashed action in [-1, 1]; PPO: the
Gaussian mean) onto the demonstrated action by mean squared error, on observations normalised with the
run's VecNormalize statistics, which are first fitted to the demonstrations. It warm-starts the
from-scratch policy (the baselines "BC from demos" and "BC + SAC"); a residual policy already starts
as the expert.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from dyngrasp_eval.datasets import load_dataset, write_dataset
from dyngrasp_eval.policy import ObservesAppliedAction
from training.algos import actor_parameters
from training.base_policy import BasePolicy, make_base_policy
from training.envs import train_seed
from training.runs import RunSpec

DAGGER_SEED_OFFSET = 50_000
"""DAgger rollouts use training seeds of env slot 9 from this episode on (training.envs scheme)."""


# ---------------------------------------------------------------------------------------- datasets
def collect_demos(
    env_id: str,
    dataset_id: str,
    n_episodes: int,
    *,
    base: str = "spin_match",
    randomization: Any = "hard",
    seed_fn: Callable[[int], int] | None = None,
    base_kwargs: dict[str, Any] | None = None,
    only_successful: bool = False,
    max_attempts: int | None = None,
    description: str | None = None,
) -> Any:
    """Roll out a base policy and write a Minari dataset (:func:`dyngrasp_eval.datasets.write_dataset`).

    Written under ``$MINARI_DATASETS_PATH`` (Minari's default: ``~/.minari/datasets``). Seeds default
    to training seeds of run 999 (disjoint from evaluation seeds). Returns the ``MinariDataset``.
    """
    import minari  # h5py and its stack: only when demos are written or read
    from minari.data_collector import EpisodeBuffer

    seed_fn = seed_fn or (lambda k: train_seed(999, 0, k))
    env = gym.make(env_id, randomization=randomization)
    policy = make_base_policy(base, env, **(base_kwargs or {}))
    buffers: list[EpisodeBuffer] = []
    k = 0
    max_attempts = max_attempts or 20 * n_episodes
    while len(buffers) < n_episodes and k < max_attempts:
        seed = seed_fn(k)
        k += 1
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        success = []
        done = False
        while not done:
            a = np.asarray(policy.act(obs, info), dtype=env.action_space.dtype)
            obs, r, te, tr, info = env.step(a)
            observations.append(obs)
            actions.append(a)
            rewards.append(float(r))
            terms.append(bool(te))
            truncs.append(bool(tr))
            success.append(bool(info["is_success"]))
            done = te or tr
        if only_successful and not info["is_success"]:
            continue
        buffers.append(
            EpisodeBuffer(
                id=len(buffers),
                seed=seed,
                observations=np.array(observations),
                actions=np.array(actions),
                rewards=rewards,
                terminations=terms,
                truncations=truncs,
                infos={"is_success": np.array(success)},
            )
        )
    if len(buffers) < n_episodes:
        raise RuntimeError(
            f"only {len(buffers)} of {n_episodes} episodes collected in {k} attempts "
            f"(only_successful={only_successful})"
        )
    write_dataset(
        dataset_id,
        buffers,
        env,
        eval_env=env,
        algorithm_name=f"dyngrasp base policy {base!r}",
        description=description
        or f"{n_episodes} episodes of base policy {base!r} on {env_id}, randomization {randomization!r}",
        author="dyngrasp",
        author_email="dyngrasp@example.org",
        code_permalink="https://example.org/dyngrasp",
    )
    env.close()
    return minari.load_dataset(dataset_id)


def load_demos(
    dataset_id: str, env: gym.Env | None = None, env_id: str | None = None
) -> dict[str, np.ndarray]:
    """Observations and actions of a Minari dataset, checked against ``env``'s raw spaces.

    A dataset whose observation or action space differs raises ``ValueError`` naming both; one recorded
    on another env id with the same spaces only warns (CatchLow and CatchHigh share spaces).
    """
    ds = load_dataset(dataset_id, env_id, env)
    obs, acts = [], []
    for ep in ds.iterate_episodes():
        obs.append(np.asarray(ep.observations)[:-1])
        acts.append(np.asarray(ep.actions))
    if not obs:
        raise ValueError(f"dataset {dataset_id!r} has no episodes")
    return {"observations": np.concatenate(obs), "actions": np.concatenate(acts), "episodes": len(obs)}


# ---------------------------------------------------------------------------------------- BC
def _bc_parameters(model: BaseAlgorithm) -> list[torch.nn.Parameter]:
    return [p for p in actor_parameters(model) if p is not getattr(model, "log_ent_coef", None)]


def _normalize(venv: VecEnv | None, obs: np.ndarray) -> np.ndarray:
    if isinstance(venv, VecNormalize):
        return venv.normalize_obs(obs)
    return obs


def _targets(model: BaseAlgorithm, actions: np.ndarray) -> np.ndarray:
    if getattr(model.policy, "squash_output", False):
        return model.policy.scale_action(actions)
    return actions


def imitation_loss(
    model: BaseAlgorithm, obs: np.ndarray, actions: np.ndarray, venv: VecEnv | None = None
) -> float:
    """Mean squared error of the policy's deterministic action against ``actions``."""
    with torch.no_grad():
        o = torch.as_tensor(_normalize(venv, obs), dtype=torch.float32)
        pred = model.policy._predict(o, deterministic=True)
        tgt = torch.as_tensor(_targets(model, actions), dtype=torch.float32)
        return float(torch.mean((pred - tgt) ** 2))


def bc_train(
    model: BaseAlgorithm,
    obs: np.ndarray,
    actions: np.ndarray,
    venv: VecEnv | None = None,
    *,
    epochs: int = 50,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
) -> list[float]:
    """Behaviour cloning of the model's actor on ``(obs, actions)``; returns the loss after each epoch."""
    model.policy.set_training_mode(True)
    params = _bc_parameters(model)
    opt = torch.optim.Adam(params, lr=lr)
    o = torch.as_tensor(_normalize(venv, obs), dtype=torch.float32)
    t = torch.as_tensor(_targets(model, actions), dtype=torch.float32)
    gen = torch.Generator().manual_seed(seed)
    losses = []
    for _ in range(epochs):
        perm = torch.randperm(len(o), generator=gen)
        for i in range(0, len(o), batch_size):
            idx = perm[i : i + batch_size]
            loss = torch.mean((model.policy._predict(o[idx], deterministic=True) - t[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        losses.append(imitation_loss(model, obs, actions, venv))
    model.policy.set_training_mode(False)
    if getattr(model, "actor_target", None) is not None:  # TD3: the target starts from the cloned actor
        model.actor_target.load_state_dict(model.actor.state_dict())
    return losses


# ---------------------------------------------------------------------------------------- DAgger
def dagger(
    model: BaseAlgorithm,
    env_id: str,
    labeller: str | BasePolicy,
    venv: VecEnv | None = None,
    *,
    iterations: int = 3,
    episodes: int = 10,
    beta0: float = 1.0,
    beta_decay: float = 0.5,
    randomization: Any = "hard",
    seed_fn: Callable[[int], int] | None = None,
    data: dict[str, np.ndarray] | None = None,
    epochs: int = 20,
    verbose: int = 0,
    base_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:
    """DAgger (Ross et al. 2011): roll out the β-mixture of labeller and learner, label every visited
    state with the labeller's action, aggregate, re-fit by BC. β_i = beta0 · beta_decay^i.

    The labeller is stateful (``reset`` plans from the observed start), so it runs alongside each
    episode and is asked for a label at every visited state. Returns per-iteration statistics.
    """
    seed_fn = seed_fn or (lambda k: train_seed(999, 9, DAGGER_SEED_OFFSET + k))
    env = gym.make(env_id, randomization=randomization)
    expert = make_base_policy(labeller, env, **(base_kwargs or {})) if isinstance(labeller, str) else labeller
    observe = expert.observe_applied_action if isinstance(expert, ObservesAppliedAction) else None
    obs_all = [data["observations"]] if data else []
    act_all = [data["actions"]] if data else []
    rng = np.random.default_rng(0)
    history = []
    k = 0
    for it in range(iterations):
        beta = beta0 * beta_decay**it
        new_obs, new_act, succ = [], [], 0
        for _ in range(episodes):
            obs, info = env.reset(seed=seed_fn(k))
            k += 1
            expert.reset(obs, info)
            done = False
            while not done:
                label = np.asarray(expert.act(obs, info), dtype=env.action_space.dtype)
                new_obs.append(obs)
                new_act.append(label)
                if rng.random() < beta:
                    a = label
                else:
                    a, _ = model.predict(_normalize(venv, obs[None]), deterministic=True)
                    a = np.clip(a[0], env.action_space.low, env.action_space.high)
                obs, _, te, tr, info = env.step(a)
                if observe is not None:  # the labeller's servo reference follows the executed action
                    observe(a)
                done = te or tr
            succ += bool(info["is_success"])
        obs_all.append(np.array(new_obs))
        act_all.append(np.array(new_act))
        o, a = np.concatenate(obs_all), np.concatenate(act_all)
        losses = bc_train(model, o, a, venv, epochs=epochs, seed=it)
        history.append(
            {
                "iteration": it,
                "beta": beta,
                "samples": len(o),
                "rollout_success": succ / episodes,
                "loss": losses[-1],
            }
        )
        if verbose:
            print(
                f"DAgger {it}: beta {beta:.2f}, {len(o)} samples, rollout success {succ}/{episodes}, "
                f"loss {losses[-1]:.4f}"
            )
    env.close()
    return history


def warm_start(
    model: BaseAlgorithm,
    venv: VecEnv,
    spec: RunSpec,
    *,
    epochs: int = 50,
    dagger_episodes: int = 10,
    verbose: int = 0,
) -> dict[str, Any]:
    """BC from ``spec.bc_dataset`` and/or DAgger, before RL (used by :func:`training.train.train`); returns
    what it did, for ``run.json``'s ``bc``."""
    if spec.residual is not None:
        raise ValueError(
            "BC/DAgger warm starts are for the from-scratch policy: a residual policy is "
            "zero-initialised, i.e. it already is the base policy"
        )
    env = gym.make(spec.env_id)
    data = None
    out: dict[str, Any] = {}
    if spec.bc_dataset:
        data = load_demos(spec.bc_dataset, env, spec.env_id)
        if isinstance(venv, VecNormalize) and venv.norm_obs:
            venv.obs_rms.update(data["observations"])  # fit the normaliser to the demos first
        before = imitation_loss(model, data["observations"], data["actions"], venv)
        losses = bc_train(
            model, data["observations"], data["actions"], venv, epochs=epochs, seed=spec.seed
        )
        out.update(
            dataset=spec.bc_dataset,
            samples=len(data["actions"]),
            episodes=data["episodes"],
            loss_before=before,
            loss_after=losses[-1],
            epochs=epochs,
        )
        if verbose:
            print(
                f"BC on {spec.bc_dataset}: {len(data['actions'])} samples, "
                f"loss {before:.4f} → {losses[-1]:.4f}"
            )
    if spec.dagger_iterations:
        out["dagger"] = dagger(
            model,
            spec.env_id,
            spec.base,
            venv,
            iterations=spec.dagger_iterations,
            episodes=dagger_episodes,
            randomization=spec.randomization,
            data=data,
            verbose=verbose,
            base_kwargs=spec.base_kwargs,
        )
    env.close()
    return out


def dataset_path(dataset_id: str) -> Path:
    """Where Minari stores ``dataset_id`` (honours ``MINARI_DATASETS_PATH``)."""
    from minari.storage.datasets_root_dir import get_dataset_path  # minari only when demos are used

    return Path(get_dataset_path(dataset_id))
