"""Train a residual (or from-scratch) policy with SB3: ``dyngrasp train``.

A run directory (layout in :mod:`training.runs`) holds everything needed to evaluate or resume it.
``resume=True`` reloads the latest complete checkpoint (its state file, written last and atomically, exists:
a run killed by SIGKILL, even while it saved, resumes from the last one it finished) — model and
optimiser states, replay buffer, VecNormalize
statistics, the training-seed counters, the RNG states and the validation history up to that step — and
continues to ``steps`` env steps with SB3's ``reset_num_timesteps=False``. The episode that was running
when the run stopped is not restored; the next training seed starts a new one.
"""

from __future__ import annotations

import json
import os
import pickle
import random
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from tqdm.auto import tqdm

from dyngrasp_env.tasks import resolve_env_id
from training.algos import CriticBurnIn, algo_class, build_model, check_hyperparameters, load_config
from training.bc import warm_start
from training.envs import check_env_kwargs, episode_counters, make_vec_env, train_seed_fns
from training.evaluate import HeldOutEvalCallback, make_eval_env
from training.runs import (
    CKPT_DIR,
    PREFIX,
    RUN_JSON,
    ResidualSpec,
    RunSpec,
    RunStatus,
    checkpoint_files,
    checkpoints,
    model_files,
)


def _tensorboard_available() -> bool:
    try:
        import tensorboard  # noqa: F401 - probe: logs go to TensorBoard only where it is installed
    except ImportError:
        return False
    return True


def rng_state(model: BaseAlgorithm) -> dict[str, Any]:
    return {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),  # noqa: NPY002 (SB3 uses the legacy global RNG)
        "python": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }


def set_rng_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])  # noqa: NPY002
    random.setstate(state["python"])
    model.action_space.np_random.bit_generator.state = state["action_space"]


class ThroughputCallback(BaseCallback):
    """Env steps per second of training wall time, validation time excluded."""

    def __init__(self, eval_cb: HeldOutEvalCallback, steps: int = 0, seconds: float = 0.0) -> None:
        super().__init__()
        self.eval_cb, self.prior_steps, self.prior_seconds = eval_cb, steps, seconds

    def _on_training_start(self) -> None:
        self._t0, self._n0, self._e0 = (
            time.perf_counter(),
            self.model.num_timesteps,
            self.eval_cb.eval_seconds,
        )

    def totals(self) -> tuple[int, float]:
        if not hasattr(self, "_t0"):
            return self.prior_steps, self.prior_seconds
        wall = time.perf_counter() - self._t0 - (self.eval_cb.eval_seconds - self._e0)
        return self.prior_steps + self.model.num_timesteps - self._n0, self.prior_seconds + wall

    def _on_step(self) -> bool:
        if self.n_calls % 1000 == 0:
            n, s = self.totals()
            self.logger.record("time/train_steps_per_s", n / max(s, 1e-9))
        return True


class RunCheckpointCallback(CheckpointCallback):
    """SB3's CheckpointCallback (model, replay buffer, VecNormalize) on a ``num_timesteps`` schedule, so a
    resumed run checkpoints where the uninterrupted one would; adds a state file (seed counters, RNG,
    throughput) that :func:`train` needs to resume exactly."""

    def __init__(
        self,
        save_freq: int,
        save_path: str | Path,
        throughput: ThroughputCallback,
        eval_cb: HeldOutEvalCallback,
    ) -> None:
        super().__init__(
            save_freq, str(save_path), name_prefix=PREFIX, save_replay_buffer=True, save_vecnormalize=True
        )
        self.throughput, self.eval_cb = throughput, eval_cb
        self._last_saved = -1

    def _on_training_start(self) -> None:
        self._last_saved = self.model.num_timesteps

    def _on_step(self) -> bool:
        if self.save_freq > 0 and self.num_timesteps // self.save_freq > self._last_saved // self.save_freq:
            self.save()
        return True

    def save(self) -> None:
        """Checkpoint now (also used at the end of a run and on interruption)."""
        self.num_timesteps = self.model.num_timesteps
        self.model.save(self._checkpoint_path(extension="zip"))
        if getattr(self.model, "replay_buffer", None) is not None:
            self.model.save_replay_buffer(self._checkpoint_path("replay_buffer_", extension="pkl"))
        if self.model.get_vec_normalize_env() is not None:
            self.model.get_vec_normalize_env().save(self._checkpoint_path("vecnormalize_", extension="pkl"))
        steps, seconds = self.throughput.totals()
        state = {
            "num_timesteps": self.num_timesteps,
            "episode_counters": episode_counters(self.training_env),
            "rng": rng_state(self.model),
            "throughput_steps": steps,
            "throughput_seconds": seconds,
            "n_evaluations": len(self.eval_cb.history),
        }
        # last and atomically: a state file marks a complete checkpoint (runs.complete_checkpoints), so a
        # run killed while it saved resumes from the one before
        path = Path(self._checkpoint_path("state_", extension="pkl"))
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        self._last_saved = self.num_timesteps


def default_label(algo: str, residual: bool, bc: bool, steps: int, dagger: bool = False) -> str:
    """The run's name in tables: ``residual SAC``, ``BC from demos``, ``DAgger``, ``BC + SAC``, ..."""
    a = algo.upper()
    if residual:
        return f"residual {a}"
    if dagger:
        warm = "BC + DAgger" if bc else "DAgger"
        return warm if steps == 0 else f"{warm} + {a}"
    if bc:
        return "BC from demos" if steps == 0 else f"BC + {a}"
    return f"{a} from scratch"


class StderrProgressBar(BaseCallback):
    """SB3's progress bar (its ``progress_bar=True`` draws with rich on stdout) as a tqdm bar on stderr,
    where progress belongs: stdout is the run's output (``--json``: one JSON document)."""

    def _on_training_start(self) -> None:
        self.bar = tqdm(total=self.locals["total_timesteps"] - self.model.num_timesteps, unit="step",
                        desc="train", dynamic_ncols=True)

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        return True

    def _on_training_end(self) -> None:
        self.close()

    def close(self) -> None:
        if getattr(self, "bar", None) is not None:
            self.bar.close()
            self.bar = None


def _make_train_env(spec: RunSpec, episodes: list[int] | None = None) -> VecEnv:
    """The run's training envs on its training seeds (``episodes``: the seed counters to resume at)."""
    return make_vec_env(
        spec.env_id,
        train_seed_fns(spec.seed, spec.n_envs),
        episodes=episodes,
        randomization=spec.randomization,
        residual=spec.residual_dict(),
        base=spec.base,
        base_kwargs=spec.base_kwargs,
        env_kwargs=spec.env_kwargs,
    )


def new_run(
    env_id: str | None,
    out: Path,
    *,
    algo: str,
    residual: bool,
    steps: int | None,
    seed: int,
    base: str,
    randomization: Any,
    config: str | Path | None,
    overrides: dict[str, Any] | None,
    bc_dataset: str | None,
    dagger_iterations: int,
    base_kwargs: dict[str, Any] | None,
    env_kwargs: dict[str, Any] | None,
    label: str | None,
) -> RunSpec:
    """The spec of a new run in ``out``, checked before anything is built (a bad ``--set`` is named)."""
    if env_id is None:
        raise ValueError("--env is required for a new run")
    if not 0 <= int(seed) < 1000:
        raise ValueError(f"seed must be in 0..999 (the training seed scheme, training.envs), got {seed}")
    if (out / RUN_JSON).exists():
        raise FileExistsError(
            f"{out} already holds a run; pass --resume to continue it or choose another --out"
        )
    cfg = load_config(algo, env_id, config, overrides)
    check_hyperparameters(algo, cfg, residual)  # before any env is built: a bad --set is named
    check_env_kwargs(env_id, env_kwargs, randomization)
    res_cfg = cfg.get("residual", {})
    steps = int(cfg.get("n_timesteps", 50_000)) if steps is None else int(steps)
    spec = RunSpec(
        env_id=env_id,
        algo=algo,
        seed=int(seed),
        steps=steps,
        randomization=randomization,
        residual=ResidualSpec(**{f.name: res_cfg[f.name] for f in fields(ResidualSpec) if f.name in res_cfg})
        if residual
        else None,
        base=base,
        base_kwargs=base_kwargs or {},
        env_kwargs=env_kwargs or {},
        bc_dataset=bc_dataset,
        dagger_iterations=dagger_iterations,
        label=label
        or default_label(algo, residual, bc_dataset is not None, steps, dagger=dagger_iterations > 0),
        config=cfg,
    )
    if not 1 <= spec.n_envs <= 10:
        raise ValueError("n_envs must be in 1..10 (training seed scheme, training.envs)")
    return spec


def resumed_run(out: Path, env_id: str | None, steps: int | None) -> RunSpec:
    """The spec of the run in ``out`` to continue (to ``steps`` env steps, when given)."""
    spec = RunSpec.read(out)
    if env_id is not None and env_id != spec.env_id:
        raise ValueError(f"{out} is a run on {spec.env_id}, cannot resume it on {env_id}")
    if steps is not None:
        spec.steps = int(steps)
    return spec


@dataclass
class Learner:
    """The model and its envs, and what a resumed run carries over (validation history, throughput)."""

    model: BaseAlgorithm
    venv: VecEnv
    history: list[dict[str, Any]] = field(default_factory=list)
    throughput_steps: int = 0
    throughput_seconds: float = 0.0


def build_learner(out: Path, spec: RunSpec, *, bc_epochs: int, dagger_episodes: int,
                  verbose: int) -> Learner:
    """A new run's envs and model (warm-started by BC/DAgger when asked); writes ``run.json`` only once
    they were built, so a bad ``--env`` or ``--set`` leaves nothing that would block the next try."""
    cfg = spec.config
    venv = _make_train_env(spec)
    if cfg.get("normalize"):
        norm = dict(cfg["normalize"]) if isinstance(cfg["normalize"], dict) else {}
        venv = VecNormalize(venv, gamma=float(cfg.get("gamma", 0.99)), **norm)
    model = build_model(spec.algo, venv, cfg, residual=spec.residual is not None, seed=spec.seed, verbose=0)
    if spec.bc_dataset or spec.dagger_iterations:
        spec.bc = warm_start(model, venv, spec, epochs=bc_epochs, dagger_episodes=dagger_episodes,
                             verbose=verbose)
    out.mkdir(parents=True, exist_ok=True)
    spec.write(out)
    return Learner(model, venv)


def restore_learner(out: Path, spec: RunSpec, *, verbose: int) -> Learner:
    """The latest complete checkpoint of the run in ``out``: model, optimiser, replay buffer, VecNormalize,
    seed counters, RNG states, the validation history and throughput up to it."""
    files = model_files(out, "latest")
    with open(files["state"], "rb") as f:
        state = pickle.load(f)
    venv = _make_train_env(spec, episodes=state["episode_counters"])
    if spec.config.get("normalize"):
        venv = VecNormalize.load(str(files["vecnormalize"]), venv)
    model = algo_class(spec.algo).load(str(files["model"]), env=venv, device="cpu")
    if files["replay_buffer"].is_file() and hasattr(model, "replay_buffer"):
        model.load_replay_buffer(str(files["replay_buffer"]))
    set_rng_state(model, state["rng"])
    history = []
    eval_path = out / "evaluations.json"
    if eval_path.is_file():
        history = json.loads(eval_path.read_text())[: state["n_evaluations"]]
    if verbose:
        print(f"resuming {out} at {model.num_timesteps} env steps, target {spec.steps}")
    return Learner(model, venv, history, state["throughput_steps"], state["throughput_seconds"])


@dataclass
class RunCallbacks:
    """What runs beside learning: validation, throughput, checkpoints (and burn-in, a progress bar)."""

    eval_env: VecEnv
    eval: HeldOutEvalCallback
    throughput: ThroughputCallback
    checkpoint: RunCheckpointCallback
    bar: StderrProgressBar | None
    all: CallbackList


def run_callbacks(out: Path, spec: RunSpec, learner: Learner, *, progress_bar: bool,
                  extra: list[BaseCallback] | None, verbose: int) -> RunCallbacks:
    """The run's callbacks: validation on the validation seeds (the learning curve, the best model), its
    throughput, checkpoints on a ``num_timesteps`` schedule, the critic burn-in of a residual run."""
    cfg = spec.config
    eval_cfg = cfg.get("eval", {})
    eval_env = make_eval_env(
        spec.env_id,
        residual=spec.residual_dict(),
        base=spec.base,
        randomization=spec.randomization,
        seed_set="validation",
        base_kwargs=spec.base_kwargs,
        env_kwargs=spec.env_kwargs,
    )
    if cfg.get("normalize"):
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    eval_cb = HeldOutEvalCallback(
        eval_env,
        eval_cfg.get("episodes", 20),
        eval_cfg.get("freq", 5000),
        out / "evaluations.json",
        best_dir=out / "best",
        history=learner.history,
        verbose=verbose,
    )
    thr_cb = ThroughputCallback(eval_cb, learner.throughput_steps, learner.throughput_seconds)
    ckpt_cb = RunCheckpointCallback(
        int(cfg.get("checkpoint", {}).get("freq", 10_000)), out / CKPT_DIR, thr_cb, eval_cb
    )
    callbacks: list[BaseCallback] = [thr_cb, eval_cb, ckpt_cb]
    burn_in = int(cfg.get("residual", {}).get("burn_in_steps", 0)) if spec.residual else 0
    if burn_in > 0:
        callbacks.insert(0, CriticBurnIn(burn_in, verbose=verbose))
    bar = StderrProgressBar() if progress_bar else None
    if bar is not None:
        callbacks.append(bar)
    callbacks += list(extra or [])
    return RunCallbacks(eval_env, eval_cb, thr_cb, ckpt_cb, bar, CallbackList(callbacks))


def learn(out: Path, spec: RunSpec, learner: Learner, cbs: RunCallbacks, *, resume: bool) -> None:
    """Learn to ``spec.steps`` env steps; whatever happens (done, stopped, Ctrl-C), checkpoint, save the
    model and normaliser and write the run's status, timesteps and throughput to ``run.json``."""
    model = learner.model
    spec.status = RunStatus.RUNNING
    spec.write(out)
    remaining = spec.steps - model.num_timesteps
    try:
        if remaining > 0:
            model.learn(
                total_timesteps=remaining,
                callback=cbs.all,
                progress_bar=False,  # StderrProgressBar instead: SB3's draws on stdout
                reset_num_timesteps=not resume,
                tb_log_name=spec.label,
            )
        else:
            cbs.all.init_callback(model)
            cbs.all.on_training_start(locals(), globals())
            cbs.all.on_training_end()
        spec.status = RunStatus.DONE if model.num_timesteps >= spec.steps else RunStatus.STOPPED
    except KeyboardInterrupt:
        spec.status = RunStatus.INTERRUPTED
        raise
    finally:
        if cbs.bar is not None:
            cbs.bar.close()  # interrupted: before anything else is printed
        if cbs.checkpoint.model is None:
            cbs.checkpoint.init_callback(model)
        if not checkpoint_files(out, model.num_timesteps)["state"].is_file():
            cbs.checkpoint.save()
        model.save(out / "model.zip")
        if model.get_vec_normalize_env() is not None:
            model.get_vec_normalize_env().save(str(out / "vecnormalize.pkl"))
        n, s = cbs.throughput.totals()
        spec.timesteps = int(model.num_timesteps)
        spec.throughput = {"env_steps": n, "train_seconds": s, "steps_per_s": n / s if s > 0 else None}
        spec.evaluations = len(cbs.eval.history)
        spec.write(out)
        learner.venv.close()
        cbs.eval_env.close()


def train(
    env_id: str | None,
    out: str | Path,
    *,
    algo: str = "sac",
    residual: bool = False,
    steps: int | None = None,
    seed: int = 0,
    base: str = "expert",
    randomization: Any = "hard",
    config: str | Path | None = None,
    overrides: dict[str, Any] | None = None,
    bc_dataset: str | None = None,
    bc_epochs: int = 50,
    dagger_iterations: int = 0,
    dagger_episodes: int = 10,
    resume: bool = False,
    progress_bar: bool = True,
    base_kwargs: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    label: str | None = None,
    verbose: int = 1,
    extra_callbacks: list[BaseCallback] | None = None,
) -> dict[str, Any]:
    """Train (or with ``resume`` continue) a run in ``out``; returns its ``run.json`` content.

    The steps: the run's :class:`~training.runs.RunSpec` (:func:`new_run` or :func:`resumed_run`), its model
    and envs (:func:`build_learner` or :func:`restore_learner`), the callbacks (:func:`run_callbacks`) and
    learning (:func:`learn`)."""
    out = Path(out)
    torch.set_num_threads(1)
    env_id = None if env_id is None else resolve_env_id(env_id)  # task names too (catch-low)
    if steps is not None and int(steps) < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if resume:
        spec = resumed_run(out, env_id, steps)
        learner = restore_learner(out, spec, verbose=verbose)
    else:
        spec = new_run(env_id, out, algo=algo, residual=residual, steps=steps, seed=seed, base=base,
                       randomization=randomization, config=config, overrides=overrides,
                       bc_dataset=bc_dataset, dagger_iterations=dagger_iterations, base_kwargs=base_kwargs,
                       env_kwargs=env_kwargs, label=label)
        learner = build_learner(out, spec, bc_epochs=bc_epochs, dagger_episodes=dagger_episodes,
                                verbose=verbose)
    log_dir = out / "logs" / f"from_{learner.model.num_timesteps}"
    formats = ["csv", "tensorboard"] if _tensorboard_available() else ["csv"]
    learner.model.set_logger(configure(str(log_dir), formats))
    cbs = run_callbacks(out, spec, learner, progress_bar=progress_bar, extra=extra_callbacks, verbose=verbose)
    learn(out, spec, learner, cbs, resume=resume)
    if verbose:
        thr = spec.throughput["steps_per_s"]
        print(
            f"{spec.label} on {spec.env_id}: {learner.model.num_timesteps} env steps"
            + (f", {thr:.1f} steps/s" if thr else "")
            + f" → {out}"
        )
    return spec.to_json()


def checkpoint_steps(out: str | Path) -> list[int]:
    """Env-step counts of the checkpoints of a run."""
    return list(checkpoints(out))


__all__ = ["train", "new_run", "resumed_run", "build_learner", "restore_learner", "run_callbacks", "learn",
           "Learner", "RunCallbacks", "checkpoint_files", "checkpoint_steps", "default_label"]
