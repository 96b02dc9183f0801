"""Tune the expert's feedback-law gains for one env id with Optuna (TPE, seeded), on tuning seeds only.

The law of :class:`expert.ExpertPolicy` has a dozen gains (closing speed, tilt and spin limits, slide,
gap closing, landing tolerance). Optuna's TPE sampler (seeded by ``--search-seed``; its first
``--startup`` trials drawn at random) proposes ``--trials`` configurations, each gain log-uniform over
:data:`SPACE`, scoring each by the number of successes on ``--episodes`` episodes with seeds ``--seed ..
--seed + episodes − 1`` under ``--randomization`` (default seeds 1000.., disjoint from the 0..99 that
``benchmarks/expert_success.py`` reports). The best configuration is re-scored on the held-out seeds
0..``--holdout`` − 1 next to the policy as shipped (DEFAULT_GAINS + the env's TUNED_GAINS), so the
selection bias of the search is visible. A configuration that loses the nominal (deterministic)
episode scores −1 unless ``--allow-nominal-loss``. ``--set GAIN=VALUE`` holds a gain outside the search
space fixed (in the trials and in the shipped policy's re-score), e.g. ``strike_hold=0.01``;
``--space GAIN=LO:HI`` searches a further gain (or another range of one in :data:`SPACE`), e.g.
``approach_speed=0.3:1.0``; ``--start JSON`` makes a given configuration (a dict of gains, e.g. another
task's ``TUNED_GAINS``) the first trial (Optuna's ``enqueue_trial``), so TPE starts from it (searched
gains it leaves out start at the shipped policy's value where it has one).

``--backend ray`` runs the trials on Ray Tune with its Optuna searcher (``OptunaSearch``, the same seeded
TPE sampler; ``--workers`` trials at once, so with more than one the proposals depend on which trial
finished first); ``--workers K`` with the local backend runs each trial's episodes on K processes
(:mod:`dyngrasp_eval.parallel`). The held-out re-score runs on the same backend.
Prints a table and one JSON line (``--out`` also writes the trials as JSON lines).

    python benchmarks/tune_expert.py --env dyngrasp/CatchLow-v0 --trials 270 --startup 150
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import optuna
from tqdm import tqdm

from dyngrasp_env.tasks import get_task
from dyngrasp_eval.parallel import Backend, ray_connect
from expert.episode_tasks import PolicyEpisodes, evaluate_on
from expert.policy import DEFAULT_GAINS, TUNED_GAINS, ExpertPolicy
from expert.rollout import evaluate

SPACE: dict[str, tuple[float, float]] = {
    "closing_decel": (8.0, 60.0), "closing_offset": (0.001, 0.05), "closing_knee": (0.05, 0.5),
    "closing_gain": (5.0, 60.0), "max_upward_spin": (6.0, 20.0), "max_tilt": (0.5, 1.2),
    "slide_gain": (0.5, 10.0), "slide_target": (0.06, 0.14), "strike_time_constant": (0.005, 0.05),
    "gap_gain": (2.0, 30.0), "gap_speed": (0.1, 1.0), "landing_tol": (0.03, 0.12),
    "max_spin": (10.0, 20.0), "braking_decel": (100.0, 800.0),
}
"""Search ranges (drawn log-uniformly) of the :class:`~expert.policy.ExpertPolicy` gains."""


def score(env_id: str, kw: dict[str, float], episodes: int, seed: int, randomization: str,
          backend: Backend | None = None) -> int:
    """Successes of the expert with gains ``kw`` on seeds ``seed .. seed + episodes − 1`` (in this process,
    or on ``backend``'s workers: the same episodes)."""
    if backend is None:
        summary, _ = evaluate(env_id, lambda e: ExpertPolicy(e, **kw), episodes, seed=seed,
                              randomization=randomization, progress=False)
    else:
        task = PolicyEpisodes(env_id, "expert", randomization, policy_kwargs=dict(kw))
        summary, _, _ = evaluate_on(task, episodes, seed, backend, progress=False)
    return summary.successes


def nominal_ok(env_id: str, kw: dict[str, float]) -> bool:
    """Does the configuration still catch the nominal (deterministic) episode?"""
    summary, _ = evaluate(env_id, lambda e: ExpertPolicy(e, **kw), 1, seed=0, randomization="none",
                          progress=False)
    return summary.successes == 1


def objective_value(env_id: str, kw: dict[str, float], a: argparse.Namespace,
                    backend: Backend | None = None) -> int:
    """A trial's score: successes on the tuning seeds, −1 if it loses the nominal episode."""
    k = score(env_id, kw, a.episodes, a.seed, a.randomization, backend)
    if not a.allow_nominal_loss and k > 0 and not nominal_ok(env_id, kw):
        k = -1  # the nominal target comes first
    return k


def _sampler(a: argparse.Namespace) -> optuna.samplers.TPESampler:
    return optuna.samplers.TPESampler(seed=a.search_seed, n_startup_trials=a.startup)


Trials = list[tuple[int, dict[str, float]]]
"""(score, gains) of each trial, in the order they were proposed."""


def search_local(a: argparse.Namespace, space: dict[str, tuple[float, float]], fixed: dict[str, float],
                 start: dict[str, float] | None, backend: Backend | None) -> Trials:
    """Optuna in this process: trials one after another (their episodes on ``backend``'s workers)."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize", sampler=_sampler(a))
    if start is not None:
        study.enqueue_trial(start, skip_if_exists=False)
    bar = tqdm(total=a.trials, desc=f"tuning {a.env}", file=sys.stderr)
    trials: Trials = []

    def objective(trial: optuna.Trial) -> int:
        kw = {k: trial.suggest_float(k, lo, hi, log=True) for k, (lo, hi) in space.items()}
        kw = {**kw, **fixed}
        k = objective_value(a.env, kw, a, backend)
        trials.append((k, kw))
        bar.update()
        bar.set_postfix(best=max(t[0] for t in trials))
        return k

    study.optimize(objective, n_trials=a.trials)
    bar.close()
    return trials


def _tune_trial(config: dict[str, Any], a: argparse.Namespace, fixed: dict[str, float]) -> None:
    """A Ray Tune trial: one configuration's score."""
    import ray.tune  # the ray extra: --backend ray only

    kw = {**{k: float(v) for k, v in config.items()}, **fixed}
    ray.tune.report({"successes": objective_value(a.env, kw, a), "kwargs": json.dumps(kw)})


def search_ray(a: argparse.Namespace, space: dict[str, tuple[float, float]], fixed: dict[str, float],
               start: dict[str, float] | None) -> Trials:
    """Ray Tune with its Optuna searcher (the same seeded TPE sampler), ``--workers`` trials at once."""
    import ray.tune  # the ray extra: --backend ray only
    from ray.tune.search.optuna import OptunaSearch  # the ray extra

    searcher = OptunaSearch(metric="successes", mode="max", sampler=_sampler(a),
                            points_to_evaluate=None if start is None else [start])
    tuner = ray.tune.Tuner(
        ray.tune.with_parameters(_tune_trial, a=a, fixed=fixed),
        param_space={k: ray.tune.loguniform(lo, hi) for k, (lo, hi) in space.items()},
        tune_config=ray.tune.TuneConfig(search_alg=searcher, num_samples=a.trials,
                                        max_concurrent_trials=a.workers or None),
        run_config=ray.tune.RunConfig(name="tune_expert", storage_path=str(Path(a.ray_storage).resolve()),
                                      verbose=0),
    )
    grid = tuner.fit()
    trials = []
    for result in sorted(grid, key=lambda r: r.metrics.get("trial_id", "")):
        if result.error is not None:
            raise RuntimeError(f"a Ray Tune trial failed: {result.error}")
        trials.append((int(result.metrics["successes"]), json.loads(result.metrics["kwargs"])))
    return trials


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--randomization", default="default")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=1000, help="first tuning seed")
    p.add_argument("--trials", type=int, default=270, help="configurations scored")
    p.add_argument("--startup", type=int, default=150,
                   help="of those, drawn at random before TPE models the rest (n_startup_trials)")
    p.add_argument("--holdout", type=int, default=100, help="held-out seeds 0..N-1 for the final check")
    p.add_argument("--search-seed", type=int, default=1, help="the TPE sampler's seed")
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--set", action="append", default=[], metavar="GAIN=VALUE",
                   help="hold a gain fixed in every trial and in the shipped policy's re-score (e.g. "
                   "strike_hold=0.01); repeatable")
    p.add_argument("--space", action="append", default=[], metavar="GAIN=LO:HI",
                   help="also search GAIN log-uniformly in [LO, HI] (approach_speed=0.3:1.0); repeatable")
    p.add_argument("--start", type=json.loads, default=None, metavar="JSON",
                   help="first trial: a dict of gains, e.g. another task's TUNED_GAINS")
    p.add_argument("--allow-nominal-loss", action="store_true",
                   help="score configurations that fail the nominal episode too (default: they score -1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="ray: the trials on Ray Tune's Optuna searcher")
    p.add_argument("--workers", type=int, default=None,
                   help="local: processes per trial's episodes; ray: trials at once (default: the CPUs)")
    p.add_argument("--ray-address", default=None,
                   help="with --backend ray: the cluster's head (default: a local Ray)")
    p.add_argument("--ray-storage", default="runs/tune_expert", help="with --backend ray: Tune's folder")
    a = p.parse_args(argv)
    if a.seed < a.holdout:
        p.error(f"--seed {a.seed} overlaps the held-out seeds 0..{a.holdout - 1}")
    if a.trials < 1 or not 0 <= a.startup:
        p.error(f"--trials must be >= 1 and --startup >= 0, got {a.trials} and {a.startup}")
    try:
        backend = Backend(a.backend, a.workers, a.ray_address)
    except ValueError as e:
        p.error(f"--backend {a.backend}: {e}")
    space = dict(SPACE)
    for item in a.space:
        key, sep, rng_txt = item.partition("=")
        lo_txt, sep2, hi_txt = rng_txt.partition(":")
        try:
            lo, hi = float(lo_txt), float(hi_txt)
        except ValueError:
            lo = hi = float("nan")
        if not (sep and sep2 and 0.0 < lo < hi):
            p.error(f"--space {item!r}: expected GAIN=LO:HI with 0 < LO < HI")
        if key not in DEFAULT_GAINS:
            p.error(f"--space {item!r}: {key!r} is not an ExpertPolicy gain")
        space[key] = (lo, hi)
    fixed: dict[str, float] = {}
    for item in a.set:
        key, sep, val = item.partition("=")
        if not sep or key in space:
            p.error(f"--set {item!r}: expected GAIN=VALUE for a gain outside the search space "
                    f"({', '.join(space)} are searched)")
        try:
            fixed[key] = float(val)
        except ValueError:
            p.error(f"--set {item!r}: {val!r} is not a number")
    if a.start is not None:
        if not isinstance(a.start, dict):
            p.error(f"--start: expected a JSON object of gains, got {a.start!r}")
        bad = sorted(set(a.start) - set(DEFAULT_GAINS) - {"max_spin"})
        if bad:
            p.error(f"--start: unknown gain(s) {bad}")
    shipped = {**DEFAULT_GAINS, **TUNED_GAINS.get(get_task(a.env).name, {})}
    start = None
    if a.start is not None:
        # a searched gain the start leaves out starts at the shipped policy's value (else TPE would draw it)
        start = {**{k: float(shipped[k]) for k in space if isinstance(shipped.get(k), (int, float))},
                 **{k: float(v) for k, v in a.start.items()}}

    started = backend.name == "ray" and ray_connect(backend)
    try:
        if backend.name == "ray":
            trials = search_ray(a, space, fixed, start)
        else:
            trials = search_local(a, space, fixed, start, backend if backend.local_workers > 1 else None)
        rescore = None if backend.name == "local" and backend.local_workers == 1 else backend
        best_k, best = max(trials, key=lambda t: t[0])
        cur_tune = score(a.env, fixed, a.episodes, a.seed, a.randomization, rescore)
        cur_hold = score(a.env, fixed, a.holdout, 0, a.randomization, rescore)
        best_hold = score(a.env, best, a.holdout, 0, a.randomization, rescore)
    finally:
        if started:
            import ray  # the ray extra: --backend ray only

            ray.shutdown()
    if a.out:
        with a.out.open("w") as out:
            for i, (k, kw) in enumerate(trials):
                out.write(json.dumps({"trial": i, "successes": k, "kwargs": kw}) + "\n")
    print(f"\n{a.env}, randomization={a.randomization}")
    print(f"{'policy':<18}{'tuning seeds':>16}{'held-out seeds':>18}")
    if fixed:
        print(f"(fixed in every row: {fixed})")
    print(f"{'policy as shipped':<18}{cur_tune:>10}/{a.episodes:<5}{cur_hold:>12}/{a.holdout}")
    print(f"{'best of search':<18}{best_k:>10}/{a.episodes:<5}{best_hold:>12}/{a.holdout}")
    print("best kwargs:", {k: round(v, 4) for k, v in best.items()})
    row = {"benchmark": "tune_expert", "env": a.env, "randomization": a.randomization,
           "tuning_seeds": [a.seed, a.seed + a.episodes - 1], "trials": len(trials), "fixed": fixed,
           "search": {"sampler": "optuna TPE", "seed": a.search_seed, "startup": a.startup,
                      "backend": backend.name},
           "space": {k: list(v) for k, v in space.items() if SPACE.get(k) != v},
           "current": {"tuning": cur_tune, "holdout": cur_hold},
           "best": {"tuning": best_k, "holdout": best_hold, "kwargs": best}, "holdout_episodes": a.holdout}
    print(json.dumps(row))
    return row


if __name__ == "__main__":
    main()
