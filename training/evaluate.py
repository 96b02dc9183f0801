"""Evaluation on held-out seeds: success rate with a Wilson 95 % interval, and catch quality from ``info``.

Episodes are reset with the validation or test seeds of :mod:`training.envs` (never training seeds) and
run with deterministic actions through SB3's ``evaluate_policy``, in this process or, with a ``backend``,
on the workers of :mod:`dyngrasp_eval.parallel` (local processes or Ray: each loads the model once,
:class:`HeldOutEpisodes`); an episode depends on its seed alone, so both give the same per-episode
results. The base policy alone ("expert alone") is evaluated through the same residual wrapper with a zero
residual, which is what a zero-initialised residual policy does at step 0.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.save_util import load_from_zip_file
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization
from tqdm.auto import tqdm

from dyngrasp_env.tasks import resolve_env_id
from dyngrasp_env.vocabulary import FAILURES
from dyngrasp_eval.episodes import wilson_interval
from dyngrasp_eval.parallel import Backend, run_seeds
from dyngrasp_eval.seeds import seed_fn
from training.algos import algo_class
from training.envs import (
    EpisodeSeedWrapper,
    find_wrapper,
    inner_envs,
    make_vec_env,
)
from training.runs import RunSpec, check_env_id, model_files, write_json, write_test_eval


class ZeroResidualAgent:
    """An SB3-``predict``-compatible agent whose residual is zero: the base policy alone."""

    def __init__(self, action_shape: tuple[int, ...]) -> None:
        self.action_shape = action_shape

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        n = observation.shape[0] if observation.ndim > 1 else 1
        return np.zeros((n, *self.action_shape), dtype=np.float32), None


def reset_seed_counters(venv: VecEnv) -> None:
    """Restart the seed sequence of every env (the same held-out episodes at each evaluation)."""
    for e in inner_envs(venv):
        find_wrapper(e, EpisodeSeedWrapper).episode = 0


def _episodes_of(agent: Any, venv: VecEnv, n_episodes: int, progress: bool = False,
                 desc: str = "eval") -> list[dict[str, Any]]:
    """``n_episodes`` deterministic episodes with ``evaluate_policy``, from the venv's next seed on
    (``progress``: a tqdm bar on stderr)."""
    episodes: list[dict[str, Any]] = []
    bar = tqdm(total=n_episodes, desc=desc, unit="ep", disable=not progress)

    def collect(locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        i = locals_["i"]
        if locals_["dones"][i] and locals_["episode_counts"][i] < locals_["episode_count_targets"][i]:
            info = locals_["infos"][i]
            if "episode" not in info:  # a Monitor-wrapped env counts only real episode ends
                return
            episodes.append(
                {
                    "seed": info.get("episode_seed"),
                    "success": bool(info["is_success"]),
                    "failure": FAILURES[int(info["failure"])],
                    "landing_spin": float(info["landing_spin"]),
                    "peak_contact_force": float(info["peak_contact_force"]),
                    "return": float(info["episode"]["r"]),
                    "length": int(info["episode"]["l"]),
                }
            )
            bar.update(1)
            bar.set_postfix(success=f"{sum(e['success'] for e in episodes)}/{len(episodes)}")

    try:
        evaluate_policy(agent, venv, n_eval_episodes=n_episodes, deterministic=True, callback=collect,
                        warn=False)
    finally:
        bar.close()
    return episodes


def run_episodes(agent: Any, venv: VecEnv, n_episodes: int, progress: bool = False,
                 desc: str = "eval") -> dict[str, Any]:
    """``n_episodes`` deterministic episodes with ``evaluate_policy``; per-episode outcomes and a summary
    (``progress``: a tqdm bar on stderr)."""
    reset_seed_counters(venv)
    t0 = time.perf_counter()
    episodes = _episodes_of(agent, venv, n_episodes, progress, desc)
    return summarize(episodes, wall_s=time.perf_counter() - t0)


@dataclass
class HeldOutEpisodes:
    """A task of :mod:`dyngrasp_eval.parallel`: held-out episodes, by seed, of a trained run (``run_dir``,
    ``which``)
    or of the base policy ``base`` alone; each worker loads the model and builds its eval env once."""

    env_id: str
    run_dir: str | None = None
    which: str | int = "final"
    base: str | None = None
    randomization: Any = None
    seed_set: str = "test"
    base_kwargs: dict | None = None

    def __getstate__(self) -> dict[str, Any]:  # what travels to a worker: the settings, not a live model
        return {k: v for k, v in self.__dict__.items() if not k.startswith("_")}

    def setup(self) -> None:
        import torch  # the train extra, already loaded by SB3 here: one thread per worker

        torch.set_num_threads(1)
        if self.run_dir is not None:
            self._agent, self._venv, _ = load_trained(self.run_dir, self.env_id, self.which,
                                                      self.randomization, self.seed_set)
        else:
            self._venv = make_eval_env(self.env_id, residual={"scale": 0.0, "include_base_action": True},
                                       base=str(self.base), randomization=self.randomization,
                                       seed_set=self.seed_set, base_kwargs=self.base_kwargs)
            self._agent = ZeroResidualAgent(self._venv.action_space.shape)
        (self._seeds,) = [find_wrapper(e, EpisodeSeedWrapper) for e in inner_envs(self._venv)]

    def run(self, seed: int) -> dict[str, Any]:
        self._seeds.seed_fn, self._seeds.episode = (lambda _k: seed), 0
        (episode,) = _episodes_of(self._agent, self._venv, 1)
        return episode


def run_sharded(task: HeldOutEpisodes, n_episodes: int, backend: Backend, progress: bool = False
                ) -> dict[str, Any]:
    """:func:`run_episodes` of ``task`` on ``backend``: the same held-out seeds and per-episode results, and
    the run's :class:`~dyngrasp_eval.parallel.RunStats` under ``parallel``."""
    fn = seed_fn(task.seed_set)
    episodes, stats = run_seeds(task, [fn(k) for k in range(n_episodes)], backend, progress=progress,
                                desc=f"eval {task.env_id}")
    return {**summarize(episodes, wall_s=stats.wall_s), "parallel": stats.to_dict()}


def summarize(episodes: list[dict[str, Any]], wall_s: float | None = None) -> dict[str, Any]:
    """Success rate, Wilson 95 % CI, failure counts and catch quality of a list of episodes."""
    n = len(episodes)
    k = sum(e["success"] for e in episodes)
    lo, hi = wilson_interval(k, n)
    landed = [e["landing_spin"] for e in episodes if e["landing_spin"] >= 0]
    failures: dict[str, int] = {}
    for e in episodes:
        failures[e["failure"]] = failures.get(e["failure"], 0) + 1
    out = {
        "episodes": n,
        "successes": k,
        "success_rate": k / n if n else float("nan"),
        "success_ci95": [lo, hi],
        "failures": failures,
        "landed_rate": len(landed) / n if n else float("nan"),
        "mean_landing_spin": float(np.mean(landed)) if landed else None,
        "mean_peak_contact_force": float(np.mean([e["peak_contact_force"] for e in episodes])) if n else None,
        "mean_return": float(np.mean([e["return"] for e in episodes])) if n else None,
        "mean_length": float(np.mean([e["length"] for e in episodes])) if n else None,
        "per_episode": episodes,
    }
    if wall_s is not None:
        out["wall_s"] = wall_s
    return out


def make_eval_env(
    env_id: str,
    *,
    residual: dict[str, Any] | None,
    base: str,
    randomization: Any,
    seed_set: str = "validation",
    n_envs: int = 1,
    base_kwargs: dict | None = None,
    env_kwargs: dict | None = None,
) -> VecEnv:
    """A DummyVecEnv over held-out seeds; with ``n_envs`` > 1 the seeds are interleaved (k·n + j)."""
    fn = seed_fn(seed_set)
    fns = [lambda k, j=j: fn(k * n_envs + j) for j in range(n_envs)]
    return make_vec_env(
        env_id,
        fns,
        randomization=randomization,
        residual=residual,
        base=base,
        base_kwargs=base_kwargs,
        env_kwargs=env_kwargs,
    )


def evaluate_base(
    env_id: str,
    base: str,
    n_episodes: int,
    randomization: Any = "hard",
    seed_set: str = "test",
    base_kwargs: dict | None = None,
    backend: Backend | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """The base policy alone (zero residual) on held-out seeds (``backend``: on its workers; ``progress``:
    a progress bar on stderr)."""
    env_id = resolve_env_id(env_id)
    _check_episodes(n_episodes)
    seed_fn(seed_set)
    if backend is not None:
        task = HeldOutEpisodes(env_id, base=base, randomization=randomization, seed_set=seed_set,
                               base_kwargs=base_kwargs)
        res = run_sharded(task, n_episodes, backend, progress=progress)
    else:
        venv = make_eval_env(
            env_id,
            residual={"scale": 0.0, "include_base_action": True},
            base=base,
            randomization=randomization,
            seed_set=seed_set,
            base_kwargs=base_kwargs,
        )
        res = run_episodes(ZeroResidualAgent(venv.action_space.shape), venv, n_episodes, progress,
                           f"eval {env_id}")
        venv.close()
    return {
        "env_id": env_id,
        "label": f"{base} alone",
        "base": base,
        "randomization": randomization,
        "seed_set": seed_set,
        **res,
    }


def load_trained(
    run_dir: str | Path,
    env_id: str | None = None,
    which: str | int = "final",
    randomization: Any = None,
    seed_set: str = "test",
) -> tuple[BaseAlgorithm, VecEnv, RunSpec]:
    """Load a run's model with an eval env over held-out seeds (its VecNormalize statistics frozen), and the
    run's spec."""
    spec = RunSpec.read(run_dir)
    check_env_id(spec, None if env_id is None else resolve_env_id(env_id), run_dir)
    files = model_files(run_dir, which)
    venv = make_eval_env(
        spec.env_id,
        residual=spec.residual_dict(),
        base=spec.base,
        randomization=spec.randomization if randomization is None else randomization,
        seed_set=seed_set,
        base_kwargs=spec.base_kwargs,
        env_kwargs=spec.env_kwargs,
    )
    if spec.config.get("normalize"):
        if not files["vecnormalize"].is_file():
            raise FileNotFoundError(
                f"{files['vecnormalize']} is missing: the model of {run_dir} was trained "
                "with VecNormalize and needs its statistics"
            )
        venv = VecNormalize.load(str(files["vecnormalize"]), venv)
        venv.training, venv.norm_reward = False, False
    model = algo_class(spec.algo).load(str(files["model"]), env=venv, device="cpu")
    return model, venv, spec


def evaluate_run(
    run_dir: str | Path,
    env_id: str | None = None,
    n_episodes: int = 100,
    randomization: Any = None,
    which: str | int = "final",
    seed_set: str = "test",
    write: bool = True,
    backend: Backend | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Evaluate a trained run on held-out seeds; on the test seeds (``write``) the result is written to the
    run's first free ``test_eval*.json`` (:func:`~training.runs.write_test_eval`), named in ``written_to``.
    ``backend``: on its workers (the same per-episode results); ``progress``: a progress bar on stderr."""
    _check_episodes(n_episodes)
    if backend is not None:
        spec = RunSpec.read(run_dir)
        check_env_id(spec, None if env_id is None else resolve_env_id(env_id), run_dir)
        seed_fn(seed_set)
        model_zip = model_files(run_dir, which)["model"]
        timesteps = int(load_from_zip_file(str(model_zip), load_data=True)[0]["num_timesteps"])
        task = HeldOutEpisodes(spec.env_id, run_dir=str(run_dir), which=which, randomization=randomization,
                               seed_set=seed_set)
        res = run_sharded(task, n_episodes, backend, progress=progress)
    else:
        model, venv, spec = load_trained(run_dir, env_id, which, randomization, seed_set)
        res = run_episodes(model, venv, n_episodes, progress, f"eval {spec.env_id}")
        timesteps = int(model.num_timesteps)
        venv.close()
    out = {
        "env_id": spec.env_id,
        "label": spec.label,
        "algo": spec.algo,
        "seed": spec.seed,
        "residual": spec.residual is not None,
        "base": spec.base,
        "model": str(which),
        "timesteps": timesteps,
        "seed_set": seed_set,
        "randomization": spec.randomization if randomization is None else randomization,
        **res,
    }
    if write and seed_set == "test":
        out["written_to"] = str(write_test_eval(run_dir, out))
    return out


def _check_episodes(n: int) -> None:
    if int(n) < 1:
        raise ValueError(f"the number of evaluation episodes must be >= 1, got {n}")


class HeldOutEvalCallback(BaseCallback):
    """Every ``eval_freq`` env steps (and at step 0), ``n_episodes`` on the validation seeds.

    Logs ``eval/success_rate`` and friends to SB3's logger (TensorBoard), appends to ``history``
    (written to ``log_path``) and saves the best model and normaliser to ``best_dir``. Its schedule
    follows ``num_timesteps``, so a resumed run evaluates where the interrupted one would have.
    """

    def __init__(
        self,
        eval_env: VecEnv,
        n_episodes: int,
        eval_freq: int,
        log_path: str | Path,
        best_dir: str | Path | None = None,
        history: list[dict] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.eval_env, self.n_episodes, self.eval_freq = eval_env, int(n_episodes), int(eval_freq)
        self.log_path = Path(log_path)
        self.best_dir = Path(best_dir) if best_dir is not None else None
        self.history: list[dict[str, Any]] = list(history or [])
        self.eval_seconds = 0.0

    @property
    def best(self) -> float:
        return max((h["success_rate"] for h in self.history), default=-1.0)

    def _on_training_start(self) -> None:
        if self.model.num_timesteps == 0 and not self.history:
            self.evaluate()

    def _on_step(self) -> bool:
        last = self.history[-1]["timesteps"] if self.history else -1
        if self.eval_freq > 0 and self.num_timesteps // self.eval_freq > max(last, 0) // self.eval_freq:
            self.evaluate()
        return True

    def evaluate(self) -> dict[str, Any]:
        t0 = time.perf_counter()
        if self.model.get_vec_normalize_env() is not None:
            sync_envs_normalization(self.model.get_env(), self.eval_env)
        best_before = self.best
        res = run_episodes(self.model, self.eval_env, self.n_episodes)
        entry = {k: v for k, v in res.items() if k != "per_episode"}
        entry["timesteps"] = int(self.model.num_timesteps)
        self.history.append(entry)
        write_json(self.log_path, self.history)
        for key in ("success_rate", "landed_rate", "mean_return", "mean_length"):
            self.logger.record(f"eval/{key}", entry[key])
        self.logger.record("eval/success_ci95_low", entry["success_ci95"][0])
        self.logger.record("eval/success_ci95_high", entry["success_ci95"][1])
        if self.num_timesteps > 0:
            self.logger.dump(self.num_timesteps)
        if self.best_dir is not None and entry["success_rate"] > best_before:
            self.best_dir.mkdir(parents=True, exist_ok=True)
            self.model.save(self.best_dir / "model.zip")
            if self.model.get_vec_normalize_env() is not None:
                self.model.get_vec_normalize_env().save(str(self.best_dir / "vecnormalize.pkl"))
        if self.verbose:
            lo, hi = entry["success_ci95"]
            print(
                f"eval @ {entry['timesteps']} steps: "
                f"success {entry['success_rate']:.2f} [{lo:.2f}, {hi:.2f}] "
                f"over {entry['episodes']} validation episodes"
            )
        self.eval_seconds += time.perf_counter() - t0
        return entry
