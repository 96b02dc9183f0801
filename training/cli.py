"""The ``train``, ``eval`` and ``compare`` subcommands of ``dyngrasp`` (:mod:`dyngrasp.cli` registers them
through :func:`register`)::

    dyngrasp train --env dyngrasp/CatchLow-v0 --algo sac --residual --steps 50000 --seed 0 --out runs/res0
    dyngrasp train --resume runs/res0 [--steps 80000]
    dyngrasp eval --env dyngrasp/CatchLow-v0 --model runs/res0 --episodes 100 --randomization hard --json
    dyngrasp eval --env catch-low --model runs/res0 --episodes 1000 --backend ray --ray-address HOST:6379
    dyngrasp eval --env dyngrasp/CatchLow-v0 --base expert --episodes 100 --out runs/expert
    dyngrasp compare runs/expert runs/res* runs/sac* --out runs/compare
    dyngrasp sweep training/configs/sweeps/residual_scale.yaml --out runs/sweep [--ray-address HOST:6379]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import yaml

from dyngrasp_env.tasks import resolve_env_id
from dyngrasp_eval.parallel import Backend
from expert.cli_args import (
    RANDOMIZATION_HELP,
    add_backend_arguments,
    backend_from_args,
    check_output_dir,
    integer,
    randomization,
)
from expert.cli_output import print_json
from training import ALGOS
from training.base_policy import BASE_POLICIES
from training.runs import RUN_JSON, RunStatus, write_test_eval


def _which(s: str) -> str | int:
    """``--which``: final, best, latest or a checkpoint's step count."""
    if s in ("final", "best", "latest"):
        return s
    try:
        steps = int(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected final, best, latest or a step count, got {s!r}") from None
    if steps < 0:
        raise argparse.ArgumentTypeError(f"a checkpoint's step count is >= 0, got {steps}")
    return steps


def _set(items: list[str], flag: str = "--set") -> dict[str, Any]:
    """``KEY=VALUE`` pairs (dotted keys nest, values parsed as YAML) → a nested overrides dict."""
    out: dict[str, Any] = {}
    for item in items:
        if "=" not in item:
            raise SystemExit(f"{flag} expects KEY=VALUE, got {item!r}")
        key, val = item.split("=", 1)
        d = out
        parts = key.split(".")
        for p in parts[:-1]:
            d = d.setdefault(p, {})
        d[parts[-1]] = yaml.safe_load(val)
    return out


def _cmd_train(args: argparse.Namespace) -> int:
    import torch  # the train extra; this module is imported by every dyngrasp subcommand

    torch.set_num_threads(1)
    if args.resume is None and (args.env is None or args.out is None):
        raise SystemExit("dyngrasp train: --env and --out are required (or --resume DIR)")
    env_id = None if args.env is None else resolve_env_id(args.env)
    overrides = _set(args.set)
    env_kwargs = _set(args.env_kwarg, flag="--env-kwarg") or None
    if args.resume is None:
        check_output_dir(args.out)
    try:
        meta = _train(args, env_id, overrides, env_kwargs)
    except KeyboardInterrupt:
        out = args.resume or args.out
        if (Path(out) / RUN_JSON).is_file():
            raise KeyboardInterrupt(f"the run is checkpointed: continue it with dyngrasp train --resume {out}"
                                    ) from None
        raise
    if args.json:
        print_json({k: v for k, v in meta.items() if k != "config"} | {"out": str(args.resume or args.out)})
    return 0 if meta["status"] == RunStatus.DONE else 1


def _train(args: argparse.Namespace, env_id: str | None, overrides: dict[str, Any],
           env_kwargs: dict[str, Any] | None) -> dict[str, Any]:
    from training.train import train  # torch and SB3 (the train extra)

    return train(
        env_id,
        args.resume or args.out,
        algo=args.algo,
        residual=args.residual,
        steps=args.steps,
        seed=args.seed,
        base=args.base,
        randomization=args.randomization,
        config=args.config,
        overrides=overrides,
        bc_dataset=args.bc_dataset,
        bc_epochs=args.bc_epochs,
        dagger_iterations=args.dagger,
        dagger_episodes=args.dagger_episodes,
        resume=args.resume is not None,
        progress_bar=not args.no_progress_bar,
        label=args.label,
        env_kwargs=env_kwargs,
    )


def _cmd_eval(args: argparse.Namespace) -> int:
    import torch  # the train extra; this module is imported by every dyngrasp subcommand

    from training.evaluate import evaluate_base, evaluate_run  # torch and SB3 (the train extra)

    torch.set_num_threads(1)
    if (args.model is None) == (args.base is None):
        raise SystemExit("dyngrasp eval: give exactly one of --model DIR or --base NAME")
    backend = backend_from_args(args)
    if backend.name == "local" and backend.local_workers == 1:
        backend = None  # this process, as before: the same episodes
    env_id = resolve_env_id(args.env)
    if args.out:
        if args.model is not None:
            raise SystemExit("dyngrasp eval: --out is for --base; a run's evaluation is written in the run")
        check_output_dir(args.out)
    if args.model is not None:
        res = evaluate_run(
            args.model, env_id, args.episodes, args.randomization, which=args.which, seed_set=args.seed_set,
            backend=backend, progress=not args.no_progress,
        )
    else:
        res = evaluate_base(
            env_id, args.base, args.episodes, args.randomization or "hard", seed_set=args.seed_set,
            backend=backend, progress=not args.no_progress,
        )
        if args.label:
            res["label"] = args.label
        if args.out:
            res["written_to"] = str(write_test_eval(args.out, res))
    if res.get("written_to"):
        print(f"test evaluation written to {res['written_to']}", file=sys.stderr)
    if args.json:
        print_json({k: v for k, v in res.items() if k != "per_episode" or args.per_episode})
    else:
        lo, hi = res["success_ci95"]
        spin = res["mean_landing_spin"]
        print(
            f"{res['env_id']}  {res.get('label')}  "
            f"({res['seed_set']} seeds, randomization {res['randomization']})"
        )
        print(
            f"  success      : {res['successes']}/{res['episodes']} = {res['success_rate']:.2f} "
            f"[{lo:.2f}, {hi:.2f}] (Wilson 95 %)"
        )
        print(f"  failures     : {res['failures']}")
        if "parallel" in res:
            par = res["parallel"]
            print(f"  backend      : {par['backend']}, {par['workers']} worker(s), "
                  f"{par['retried_episodes']} episode(s) retried after a worker died")
        print(
            f"  landing spin : {spin:.2f} rad/s (mean over landed)"
            if spin is not None
            else "  landing spin : –"
        )
    return 0


def _cmd_compare(args: argparse.Namespace) -> int:
    from training.compare import compare  # SB3 through training.evaluate (the train extra)

    check_output_dir(args.out)
    res = compare(args.runs, args.out, args.title)
    for note in res["notes"]:
        print(f"note: {note}", file=sys.stderr)
    if args.json:
        print_json(res)
    else:
        print(res["table"])
        print(f"plot: {res['plot']}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from training.sweep import load_sweep, sweep  # Ray Tune (the ray extra) and SB3 (the train extra)

    backend = Backend("ray", args.workers, args.ray_address)
    cfg = load_sweep(args.config)  # a bad config is named before Ray starts
    check_output_dir(args.out)
    print(f"sweep {args.config}: {cfg.n_trials} trial(s) in {args.out}", file=sys.stderr)
    res = sweep(args.config, args.out, backend, verbose=0 if args.json else 1)
    if res["resumed"]:
        print(f"resumed the sweep in {args.out}: finished trials kept, the others continued", file=sys.stderr)
    for err in res["errors"]:
        print(f"error: {err}", file=sys.stderr)
    if args.json:
        print_json({k: v for k, v in res.items() if k not in ("table", "trials_table")})
    else:
        print(res["trials_table"])
        if res.get("table"):
            print()
            print(res["table"])
            print(f"plot: {res['plot']}")
    return 1 if res["errors"] else 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Register ``train``, ``eval`` and ``compare`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "train",
        help="train a residual or from-scratch policy (SB3)",
        description="Train a residual (--residual) or from-scratch policy with SB3.",
    )
    p.add_argument("--env", help="env id or task name, e.g. dyngrasp/CatchLow-v0 or catch-low")
    p.add_argument("--algo", default="sac", choices=ALGOS, help="SB3 algorithm (tqc: sb3-contrib)")
    p.add_argument("--residual", action="store_true", help="learn a residual on top of --base")
    p.add_argument(
        "--base", default="expert", choices=BASE_POLICIES, help="base policy (residual, DAgger labeller)"
    )
    p.add_argument(
        "--steps", type=integer(0), default=None, help="env steps (default: the config's n_timesteps)"
    )
    p.add_argument(
        "--seed", type=integer(0, 999), default=0, help="run seed, 0-999 (training seeds: training.envs)"
    )
    p.add_argument("--out", help="run directory")
    p.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its latest checkpoint")
    p.add_argument("--randomization", type=randomization, default="hard",
                   help=f"training and validation episodes: {RANDOMIZATION_HELP} (default hard)")
    p.add_argument("--config", help="YAML config file (default training/configs/<algo>.yaml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value, e.g. --set residual.scale=0.5 --set eval.freq=2000",
    )
    p.add_argument(
        "--env-kwarg",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="gym.make kwarg of the training and evaluation envs, e.g. --env-kwarg reward_type=sparse",
    )
    p.add_argument("--bc-dataset", help="Minari dataset id for a behaviour-cloning warm start")
    p.add_argument("--bc-epochs", type=integer(1), default=50,
                   help="epochs of behaviour cloning on --bc-dataset")
    p.add_argument(
        "--dagger", type=integer(0), default=0, metavar="N", help="DAgger iterations with --base as labeller"
    )
    p.add_argument("--dagger-episodes", type=integer(1), default=10,
                   help="episodes the learner runs (and --base labels) per DAgger iteration")
    p.add_argument("--label", help="method name in tables (default from the options)")
    p.add_argument("--no-progress-bar", action="store_true", help="no progress bar (it is drawn on stderr)")
    p.add_argument("--json", action="store_true", help="print the run's summary as one JSON object")
    p.set_defaults(func=_cmd_train)

    p = subparsers.add_parser("eval", help="evaluate a trained run or a base policy on held-out seeds")
    p.add_argument("--env", required=True, help="env id or task name")
    p.add_argument("--model", metavar="DIR", help="run directory")
    p.add_argument("--base", choices=BASE_POLICIES, help="evaluate this base policy alone instead")
    p.add_argument(
        "--which", type=_which, default="final", help="final, best, latest or a checkpoint's step count"
    )
    p.add_argument("--episodes", type=integer(1), default=100, help="held-out episodes to run (>= 1)")
    p.add_argument(
        "--randomization", type=randomization, default=None,
        help=f"{RANDOMIZATION_HELP}; default: the run's (hard for --base)",
    )
    p.add_argument("--seed-set", default="test", choices=("test", "validation"),
                   help="held-out seeds: test (the tables) or validation (the learning curves)")
    p.add_argument(
        "--out", help="with --base: write DIR/test_eval.json (an input of compare; never overwritten)"
    )
    p.add_argument("--label", help="with --base: method name (default '<base> alone')")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--per-episode", action="store_true", help="with --json: include every episode")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (it is drawn on stderr)")
    add_backend_arguments(p, "episodes at once")
    p.set_defaults(func=_cmd_eval)

    p = subparsers.add_parser("compare", help="table and learning-curve plot of runs and base policies")
    p.add_argument("runs", nargs="+", help="run directories and base-policy result directories")
    p.add_argument("--out", required=True, help="folder for table.md and learning_curve.png")
    p.add_argument("--title", help="title of the learning-curve plot")
    p.add_argument("--json", action="store_true", help="print rows, table, plot and notes as one JSON object")
    p.set_defaults(func=_cmd_compare)

    p = subparsers.add_parser("sweep", help="a grid or search over training configs and seeds (Ray Tune)",
                              description="Each trial a `dyngrasp train` run in DIR/trials/<name>, then "
                              "a test evaluation; DIR/results/ the tables and the learning curves. Run it "
                              "again to resume it.")
    p.add_argument("config", help="sweep YAML (e.g. training/configs/sweeps/residual_scale.yaml)")
    p.add_argument("--out", required=True, help="the sweep's folder (trials, Tune state, results)")
    p.add_argument("--workers", type=integer(1), default=None,
                   help="CPUs of the Ray started for the sweep (default: this machine's)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="run the trials on the cluster at ADDR (HOST:PORT or auto) instead")
    p.add_argument("--json", action="store_true", help="print the trials and the results as one JSON object")
    p.set_defaults(func=_cmd_sweep)

