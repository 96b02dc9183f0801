"""``dyngrasp sweep CONFIG.yaml --out DIR``: a grid or a search over training configs and seeds on Ray Tune.

Each trial is one :func:`training.train.train` run (what ``dyngrasp train`` does) in its own folder
``DIR/trials/<name>`` — a normal run directory: ``dyngrasp eval``, ``compare`` and ``train --resume`` work
on it — followed by a test evaluation (``test_episodes``). At the end, ``DIR/results/`` holds
:func:`training.compare.compare`'s ``table.md`` and ``learning_curve.png`` (trials that differ only in
their seed pooled into one row) and ``trials.md``, one row per trial.

Resumable: Tune's experiment state lives in ``DIR/tune``; running the same command again restores it
(``Tuner.restore``): finished trials are kept, unfinished and errored ones run again, and a trial whose
run folder holds a checkpoint continues from it (``train(resume=True)``) instead of from step 0. A trial
whose actor died is re-run the same way (``FailureConfig.max_failures``). ``DIR/sweep.yaml`` records the
config; another config in the same ``DIR`` is refused.

The config (an example: ``training/configs/sweeps/residual_scale.yaml``)::

    env: dyngrasp/CatchLow-v0        # the run's settings, as dyngrasp train's flags
    seed: 0                          # (when the grid has no seed)
    algo: sac
    residual: true
    base: expert
    randomization: hard
    steps: 50000
    config: null                     # a training config file (default training/configs/<algo>.yaml)
    set: {eval.freq: 5000}           # --set overrides of every trial
    grid:                            # every combination (Ray Tune's grid_search)
      seed: [0, 1, 2]                # a train() argument (seed, algo, steps, residual, base, ...)
      residual.scale: [0.01, 0.03]   # or a dotted config key, as --set
    search:                          # sampled, num_samples times per grid point (seeded by search_seed)
      residual.action_penalty: {loguniform: [0.1, 3.0]}   # loguniform, uniform: [lo, hi]; choice: [...]
    num_samples: 1
    search_seed: 0
    test_episodes: 100
    cpus_per_trial: 1
    max_concurrent: null             # default: as many trials as the CPUs hold
    max_failures: 2                  # re-runs of a trial whose worker died
"""

from __future__ import annotations

import itertools
import json
import math
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from dyngrasp_env.tasks import resolve_env_id
from dyngrasp_eval.parallel import Backend, ray_connect
from training import ALGOS
from training.algos import load_config
from training.base_policy import BASE_POLICIES
from training.runs import RUN_JSON, RunSpec, RunStatus, test_eval_files, write_json

TRAIN_ARGS = ("seed", "algo", "steps", "residual", "base", "randomization")
"""Grid or search keys that set a :func:`~training.train.train` argument; any other key is a ``--set``."""
DISTRIBUTIONS = ("loguniform", "uniform", "choice")
_DEFAULTS: dict[str, Any] = {
    "seed": 0, "algo": "sac", "residual": True, "base": "expert", "randomization": "hard", "steps": None,
    "config": None, "set": {}, "grid": {}, "search": {}, "num_samples": 1, "search_seed": 0,
    "test_episodes": 100, "cpus_per_trial": 1, "max_concurrent": None, "max_failures": 2,
}
"""The schema's defaults: ``dyngrasp train``'s for the run's settings; one CPU and two re-runs per trial."""
_KEYS = {"env", *_DEFAULTS}
TUNE_DIR, TRIALS_DIR, RESULTS_DIR, CONFIG_COPY = "tune", "trials", "results", "sweep.yaml"


@dataclass
class SweepConfig:
    """A checked sweep config (:func:`load_sweep`)."""

    env: str
    seed: int
    algo: str
    residual: bool
    base: str
    randomization: Any
    steps: int | None
    config: str | None
    set: dict[str, Any]
    grid: dict[str, list]
    search: dict[str, dict[str, list]]
    num_samples: int
    search_seed: int
    test_episodes: int
    cpus_per_trial: int
    max_concurrent: int | None
    max_failures: int
    source: dict[str, Any] = field(default_factory=dict, repr=False)

    @property
    def n_trials(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) * self.num_samples


def _fail(path: str | Path, message: str) -> None:
    raise ValueError(f"sweep config {path}: {message}")


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and check a sweep config; every bad value is named before any trial starts."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep config {path} not found")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"sweep config {path}: not YAML: {e}") from None
    if not isinstance(raw, dict):
        _fail(path, "expected a mapping of settings")
    unknown = sorted(set(raw) - _KEYS)
    if unknown:
        _fail(path, f"unknown key(s) {unknown}; valid: {', '.join(sorted(_KEYS))}")
    if "env" not in raw:
        _fail(path, "'env' is required")
    c = {**_DEFAULTS, **raw}
    try:
        c["env"] = resolve_env_id(str(c["env"]))
    except ValueError as e:
        _fail(path, f"env: {e}")
    for key in ("set", "grid", "search"):
        if not isinstance(c[key] or {}, dict):
            _fail(path, f"{key!r} must be a mapping, got {c[key]!r}")
        c[key] = dict(c[key] or {})
    for key, values in c["grid"].items():
        if not isinstance(values, list) or not values:
            _fail(path, f"grid.{key} must be a non-empty list of values, got {values!r}")
    for key, spec in c["search"].items():
        if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in DISTRIBUTIONS):
            _fail(path, f"search.{key}: expected one of {{{', '.join(DISTRIBUTIONS)}: ...}}, got {spec!r}")
        (kind, arg), = spec.items()
        if kind == "choice" and not (isinstance(arg, list) and arg):
            _fail(path, f"search.{key}.choice must be a non-empty list, got {arg!r}")
        if kind != "choice" and not (isinstance(arg, list) and len(arg) == 2
                                     and all(isinstance(v, (int, float)) for v in arg) and arg[0] < arg[1]
                                     and (kind == "uniform" or arg[0] > 0)):
            _fail(path, f"search.{key}.{kind} must be [lo, hi] with {'0 < ' if kind == 'loguniform' else ''}"
                        f"lo < hi, got {arg!r}")
    both = sorted(set(c["grid"]) & set(c["search"]))
    if both:
        _fail(path, f"{both} are in both grid and search")
    for key in ("num_samples", "cpus_per_trial", "test_episodes", "max_failures", "search_seed"):
        low = 0 if key in ("test_episodes", "max_failures", "search_seed") else 1
        if isinstance(c[key], bool) or not isinstance(c[key], int) or c[key] < low:
            _fail(path, f"{key} must be an integer >= {low}, got {c[key]!r}")
    limit = c["max_concurrent"]
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, int) or limit < 1):
        _fail(path, f"max_concurrent must be an integer >= 1 or null, got {c['max_concurrent']!r}")
    if c["search"] and not c["num_samples"]:
        _fail(path, "num_samples must be >= 1")
    # every grid point's train() arguments and config resolve (a typo in a value shows now, not in trial 7)
    for point in _grid_points(c["grid"]):
        args = {**{k: c[k] for k in TRAIN_ARGS}, **{k: v for k, v in point.items() if k in TRAIN_ARGS}}
        if args["algo"] not in ALGOS:
            _fail(path, f"algo {args['algo']!r} is not one of {', '.join(ALGOS)}")
        if args["base"] not in BASE_POLICIES:
            _fail(path, f"base {args['base']!r} is not one of {', '.join(BASE_POLICIES)}")
        seed = args["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 1000:
            _fail(path, f"seed {args['seed']!r} must be an integer in 0..999 (the training seed scheme)")
        try:
            load_config(args["algo"], c["env"], c["config"], overrides(c["set"], point))
        except (ValueError, FileNotFoundError, KeyError) as e:
            _fail(path, str(e))
    fields = {k: c[k] for k in _KEYS}
    return SweepConfig(**fields, source=raw)


def _grid_points(grid: dict[str, list]) -> list[dict[str, Any]]:
    keys = list(grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*grid.values())] or [{}]


def overrides(fixed: dict[str, Any], params: dict[str, Any]) -> dict[str, Any]:
    """The nested ``--set`` overrides of ``fixed`` and a trial's dotted keys (train() arguments left out)."""
    out: dict[str, Any] = {}
    for key, val in [*fixed.items(), *((k, v) for k, v in params.items() if k not in TRAIN_ARGS)]:
        d = out
        parts = str(key).split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = val
    return out


def trial_name(params: dict[str, Any]) -> str:
    """A trial's folder name from its parameters (sorted), e.g. ``residual.scale=0.01,seed=0``."""
    parts = [f"{k}={_short(v)}" for k, v in sorted(params.items())]
    return re.sub(r"[^A-Za-z0-9_.,=+-]", "_", ",".join(parts)) or "trial"


def _short(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def method_label(cfg: SweepConfig, params: dict[str, Any]) -> str:
    """The trial's label in compare's table: the method and every parameter but the seed (seeds pooled)."""
    from training.train import default_label  # torch and SB3 (the train extra): in the trial only

    algo = params.get("algo", cfg.algo)
    residual = params.get("residual", cfg.residual)
    steps = params.get("steps", cfg.steps) or 1
    rest = {k: v for k, v in params.items() if k != "seed"}
    return default_label(algo, residual, False, steps) + (f" {trial_name(rest)}" if rest else "")


# ---------------------------------------------------------------------------- one trial
def run_trial(params: dict[str, Any], cfg: SweepConfig, out: str) -> dict[str, Any]:
    """One trial: train (or resume) its run folder, evaluate it on the test seeds; its metrics."""
    from training.evaluate import evaluate_run  # torch and SB3 (the train extra): in the trial only
    from training.train import train  # torch and SB3 (the train extra): in the trial only

    run_dir = Path(out) / TRIALS_DIR / trial_name(params)
    args = {k: params.get(k, getattr(cfg, k)) for k in TRAIN_ARGS}
    spec = RunSpec.read(run_dir) if (run_dir / RUN_JSON).is_file() else None
    if spec is not None and spec.status != RunStatus.DONE:
        try:
            spec = RunSpec.from_json(train(None, run_dir, resume=True, progress_bar=False, verbose=0))
        except FileNotFoundError:  # stopped before its first complete checkpoint: nothing to resume from
            shutil.rmtree(run_dir)
            spec = None
    if spec is None:
        if run_dir.exists():
            shutil.rmtree(run_dir)  # a folder without run.json: a trial killed while it set up
        spec = RunSpec.from_json(train(
            cfg.env, run_dir, algo=args["algo"], residual=bool(args["residual"]), steps=args["steps"],
            seed=int(args["seed"]), base=args["base"], randomization=args["randomization"], config=cfg.config,
            overrides=overrides(cfg.set, params), progress_bar=False, label=method_label(cfg, params),
            verbose=0))
    test = None
    if cfg.test_episodes:
        done = [f for f in test_eval_files(run_dir) if _episodes(f) >= cfg.test_episodes]
        test = (json.loads(done[0].read_text()) if done
                else evaluate_run(run_dir, cfg.env, cfg.test_episodes, seed_set="test"))
    return {
        "trial": trial_name(params), "run_dir": str(run_dir), "status": spec.status.value,
        "timesteps": int(spec.timesteps), "evaluations": int(spec.evaluations or 0),
        "validation_best": _best_validation(run_dir),
        "test_success_rate": None if test is None else float(test["success_rate"]),
        "test_episodes": 0 if test is None else int(test["episodes"]),
        **{f"param/{k}": v for k, v in params.items()},
    }


def _episodes(path: Path) -> int:
    return int(json.loads(path.read_text()).get("episodes", 0))


def _best_validation(run_dir: Path) -> float | None:
    path = run_dir / "evaluations.json"
    if not path.is_file():
        return None
    hist = json.loads(path.read_text()) or []
    return max((float(h["success_rate"]) for h in hist), default=None)


def _tune_trial(config: dict[str, Any], cfg: SweepConfig, out: str) -> None:
    """The Ray Tune function trainable: one trial, its metrics reported once at the end."""
    import ray.tune  # the ray extra: the sweep runs on Ray Tune

    ray.tune.report(run_trial(dict(config), cfg, out))


# ---------------------------------------------------------------------------- the sweep
def _param_space(cfg: SweepConfig) -> dict[str, Any]:
    import ray.tune  # the ray extra: the sweep runs on Ray Tune

    space: dict[str, Any] = {k: ray.tune.grid_search(list(v)) for k, v in cfg.grid.items()}
    for key, spec in cfg.search.items():
        (kind, arg), = spec.items()
        space[key] = ray.tune.choice(list(arg)) if kind == "choice" else getattr(ray.tune, kind)(*arg)
    return space


def sweep(config_path: str | Path, out: str | Path, backend: Backend | None = None, verbose: int = 1
          ) -> dict[str, Any]:
    """Run (or resume) the sweep of ``config_path`` in ``out``; the trials' rows, the tables and the plot."""
    import ray.tune  # the ray extra: the sweep runs on Ray Tune
    from ray.tune.search.basic_variant import BasicVariantGenerator  # the ray extra

    from training.compare import compare  # SB3 through training.evaluate (the train extra)

    cfg = load_sweep(config_path)
    out = Path(out).resolve()
    recorded = out / CONFIG_COPY
    if recorded.is_file():
        if yaml.safe_load(recorded.read_text()) != cfg.source:
            raise ValueError(f"{out} holds a sweep of another config ({recorded}); choose another --out, or "
                             "run that config again to resume it")
    elif out.exists() and any(out.iterdir()):
        raise FileExistsError(f"{out} exists and holds no sweep; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    recorded.write_text(yaml.safe_dump(cfg.source, sort_keys=False))
    backend = backend or Backend("ray")
    started = ray_connect(backend)
    try:
        trainable = ray.tune.with_resources(ray.tune.with_parameters(_tune_trial, cfg=cfg, out=str(out)),
                                            {"cpu": cfg.cpus_per_trial})
        tune_dir = out / TUNE_DIR
        resumed = ray.tune.Tuner.can_restore(str(tune_dir))
        if resumed:
            tuner = ray.tune.Tuner.restore(str(tune_dir), trainable=trainable, resume_unfinished=True,
                                           restart_errored=True)
        else:
            tuner = ray.tune.Tuner(
                trainable, param_space=_param_space(cfg),
                tune_config=ray.tune.TuneConfig(
                    num_samples=cfg.num_samples,
                    # the limit goes to the generator itself: Tune ignores max_concurrent_trials (with a
                    # warning) when it is given a BasicVariantGenerator
                    search_alg=BasicVariantGenerator(random_state=cfg.search_seed,
                                                     max_concurrent=cfg.max_concurrent or 0),
                    trial_dirname_creator=lambda trial: trial_name(trial.config)),
                run_config=ray.tune.RunConfig(
                    name=TUNE_DIR, storage_path=str(out), verbose=verbose,
                    failure_config=ray.tune.FailureConfig(max_failures=cfg.max_failures)))
        grid = tuner.fit()
    finally:
        if started:
            ray.shutdown()
    rows, errors = [], []
    for result in grid:
        if result.error is not None:
            errors.append(f"{trial_name(result.config)}: {type(result.error).__name__}: {result.error}")
        elif result.metrics and "trial" in result.metrics:
            rows.append({k: v for k, v in result.metrics.items() if k in _ROW_KEYS or k.startswith("param/")})
    rows.sort(key=lambda r: r["trial"])
    results = out / RESULTS_DIR
    results.mkdir(exist_ok=True)
    table = trials_table(rows)
    (results / "trials.md").write_text(table + "\n")
    report: dict[str, Any] = {"out": str(out), "resumed": resumed, "trials": rows, "errors": errors,
                              "trials_table": table}
    if rows:
        cmp = compare([r["run_dir"] for r in rows], results, title=f"sweep {Path(config_path).name}")
        report.update(table=cmp["table"], plot=cmp["plot"], notes=cmp["notes"])
    write_json(results / "sweep.json", report)
    return report


_ROW_KEYS = ("trial", "run_dir", "status", "timesteps", "evaluations", "validation_best", "test_success_rate",
             "test_episodes")


def trials_table(rows: list[dict[str, Any]]) -> str:
    """One markdown row per trial: its parameters, steps, best validation and test success."""
    params = sorted({k for r in rows for k in r if k.startswith("param/")})
    head = ["trial", *[p.removeprefix("param/") for p in params], "status", "env steps", "best validation",
            "test success"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        test = "–" if r["test_success_rate"] is None else f"{100 * r['test_success_rate']:.0f} % of " \
                                                          f"{r['test_episodes']}"
        best = "–" if r["validation_best"] is None else f"{100 * r['validation_best']:.0f} %"
        lines.append("| " + " | ".join([r["trial"], *[_short(r.get(p)) for p in params], r["status"],
                                        str(r["timesteps"]), best, test]) + " |")
    return "\n".join(lines)
