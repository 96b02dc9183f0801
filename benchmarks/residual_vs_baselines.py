"""Residual SAC against its baselines on the ``hard`` randomisation (issue 6, "What it must show").

For every env: the base policy alone (the expert), residual SAC and SAC from scratch over several
seeds, and with ``--demos`` (or ``--make-demos``) BC from demos and BC + SAC; each evaluated on
``--episodes`` test-seed episodes (training.envs seed scheme: never a training or validation seed).
Also measured: the zero-init check (residual SAC's validation success at step 0 against the base
policy's on the same episodes; the returns must agree exactly) and training throughput of residual
vs plain SAC under identical settings (``--throughput-steps`` each, same learning_starts).
Writes ``OUT/results.json``, ``OUT/table.md`` and ``OUT/learning_curve.png`` (``training.compare``).

Full benchmark (≈15 min per 50k-step SAC run on a 2-core machine, ≈2 h in all)::

    python benchmarks/residual_vs_baselines.py --out runs/benchmark

``--residual-algos sac tqc`` adds residual TQC (``sb3_contrib``, ``training/configs/tqc.yaml``) beside
residual SAC, with its own zero-init check and gap closed (runs ``residual_tqc_seed*``).

Smoke form::

    python benchmarks/residual_vs_baselines.py --steps 400 --episodes 5 --seeds 1 --eval-episodes 3 \\
        --throughput-steps 300 --base spin_match --out runs/benchmark_smoke
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path
from typing import Any

import torch

from training.compare import compare
from training.evaluate import evaluate_base, evaluate_run
from training.runs import RUN_JSON, read_run, write_json
from training.train import train


def _train_and_test(env_id: str, out: Path, episodes: int, **kw: Any) -> dict[str, Any]:
    if (out / RUN_JSON).is_file() and read_run(out)["status"] == "done":
        print(f"  {out} exists, reusing it")
    elif (out / RUN_JSON).is_file():
        train(None, out, resume=True, steps=kw["steps"], progress_bar=kw.get("progress_bar", True))
    else:
        train(env_id, out, **kw)
    return evaluate_run(out, env_id, episodes)


def throughput(env_id: str, base: str, steps: int, out: Path, randomization: str) -> dict[str, Any]:
    """Env steps/s of residual and plain SAC with identical hyperparameters (validation excluded)."""
    same = {
        "learning_starts": 100,
        "eval": {"freq": 0, "episodes": 1},
        "checkpoint": {"freq": 0},
        "residual": {"burn_in_steps": 0, "hyperparams": {"learning_starts": 100}},
    }
    res = {}
    for name, residual in (("plain_sac", False), ("residual_sac", True)):
        d = out / f"throughput_{name}"
        if d.exists():
            import shutil

            shutil.rmtree(d)
        meta = train(
            env_id,
            d,
            algo="sac",
            residual=residual,
            steps=steps,
            base=base,
            seed=0,
            randomization=randomization,
            overrides=same,
            progress_bar=False,
            verbose=0,
        )
        res[name] = meta["throughput"]["steps_per_s"]
    res["ratio"] = res["residual_sac"] / res["plain_sac"]
    return res


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=["dyngrasp/CatchLow-v0", "dyngrasp/GraspLow-v0"])
    p.add_argument(
        "--seeds",
        nargs="+",
        type=int,
        default=[3, 1],
        help="seeds per env, in --envs order (issue: 3 for CatchLow, ≥ 1 for GraspLow)",
    )
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--episodes", type=int, default=100, help="test episodes per model")
    p.add_argument("--eval-episodes", type=int, default=None, help="validation episodes (default: config)")
    p.add_argument("--base", default="expert")
    p.add_argument("--randomization", default="hard")
    p.add_argument("--demos", nargs="*", default=None,
                   help="Minari dataset id per env (BC baselines); '-' for an env without them")
    p.add_argument("--bc-seeds", type=int, default=None,
                   help="BC and BC + SAC for the first K seeds of each env only (default: every seed)")
    p.add_argument(
        "--make-demos",
        type=int,
        default=0,
        metavar="N",
        help="collect N base-policy episodes per env as the BC dataset",
    )
    p.add_argument("--residual-algos", nargs="+", default=["sac"], choices=["sac", "td3", "tqc"],
                   help="residual learners to train (SAC is the issue's; TQC if it helps)")
    p.add_argument("--throughput-steps", type=int, default=3000)
    p.add_argument("--out", type=Path, default=Path("runs/benchmark"))
    p.add_argument("--no-progress-bar", action="store_true")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    seeds = args.seeds + [args.seeds[-1]] * (len(args.envs) - len(args.seeds))
    overrides: dict[str, Any] = {}
    if args.eval_episodes:
        overrides["eval"] = {"episodes": args.eval_episodes, "freq": max(args.steps // 10, 1)}
    t0 = time.perf_counter()
    results: dict[str, Any] = {
        "host": platform.node(),
        "steps": args.steps,
        "episodes": args.episodes,
        "base": args.base,
        "randomization": args.randomization,
        "envs": {},
    }
    dirs: list[Path] = []
    for i, env_id in enumerate(args.envs):
        name = env_id.split("/")[-1]
        root = args.out / name
        root.mkdir(parents=True, exist_ok=True)
        print(f"== {env_id}: base policy {args.base!r} alone on {args.episodes} test episodes")
        label = "expert alone" if args.base == "expert" else f"{args.base} alone"
        base_res = evaluate_base(env_id, args.base, args.episodes, args.randomization)
        base_res["label"] = label
        (root / "base").mkdir(exist_ok=True)
        write_json(root / "base" / "test_eval.json", base_res)
        dirs.append(root / "base")
        env_res: dict[str, Any] = {"base_success": base_res["success_rate"], "runs": []}
        demos = None
        if args.demos:
            demos = None if args.demos[i] == "-" else args.demos[i]
        elif args.make_demos:
            from training.bc import collect_demos

            demos = f"dyngrasp/{name.lower()}/{args.base}-v0"
            collect_demos(env_id, demos, args.make_demos, base=args.base, randomization=args.randomization)
        common = dict(
            algo="sac",
            steps=args.steps,
            base=args.base,
            randomization=args.randomization,
            overrides=overrides,
            progress_bar=not args.no_progress_bar,
        )
        for seed in range(seeds[i]):
            plan = [(f"residual_{a}", dict(residual=True, algo=a)) for a in args.residual_algos]
            plan += [("sac_scratch", dict(residual=False))]
            if demos and (args.bc_seeds is None or seed < args.bc_seeds):
                plan += [("bc", dict(bc_dataset=demos, steps=0)), ("bc_sac", dict(bc_dataset=demos))]
            for method, extra in plan:
                out = root / f"{method}_seed{seed}"
                print(f"-- {env_id} {method} seed {seed} → {out}")
                res = _train_and_test(env_id, out, args.episodes, seed=seed, **{**common, **extra})
                meta = read_run(out)
                hist = json.loads((out / "evaluations.json").read_text())
                entry = {
                    "method": method,
                    "seed": seed,
                    "dir": str(out),
                    "test_success": res["success_rate"],
                    "test_ci95": res["success_ci95"],
                    "steps_per_s": meta["throughput"]["steps_per_s"],
                }
                if method.startswith("residual_"):
                    n_val = hist[0]["episodes"]
                    val_base = evaluate_base(
                        env_id, args.base, n_val, args.randomization, seed_set="validation"
                    )
                    entry["zero_init_check"] = {
                        "step0_success": hist[0]["success_rate"],
                        "base_success": val_base["success_rate"],
                        "returns_equal": hist[0]["mean_return"] == val_base["mean_return"],
                        "never_below_base_at_step0": hist[0]["success_rate"] >= val_base["success_rate"],
                    }
                env_res["runs"].append(entry)
                dirs.append(out)
        print(f"-- {env_id}: throughput, residual vs plain SAC, {args.throughput_steps} steps each")
        env_res["throughput"] = throughput(env_id, args.base, args.throughput_steps, root, args.randomization)
        b = base_res["success_rate"]
        for a in args.residual_algos:
            rates = [r["test_success"] for r in env_res["runs"] if r["method"] == f"residual_{a}"]
            if rates and b < 1.0:
                key = "residual_gap_closed" if a == "sac" else f"residual_{a}_gap_closed"
                env_res[key] = (sum(rates) / len(rates) - b) / (1.0 - b)
        results["envs"][env_id] = env_res
    cmp = compare(dirs, args.out, title=f"{args.randomization} randomisation, {args.steps} env steps per run")
    results["wall_s"] = time.perf_counter() - t0
    results["table"] = cmp["rows"]
    write_json(args.out / "results.json", results)
    print(cmp["table"])
    for env_id, r in results["envs"].items():
        t = r["throughput"]
        print(
            f"{env_id}: throughput plain SAC {t['plain_sac']:.1f} steps/s, "
            f"residual SAC {t['residual_sac']:.1f} "
            f"steps/s (ratio {t['ratio']:.2f}); zero-init checks: "
            f"{[x['zero_init_check'] for x in r['runs'] if 'zero_init_check' in x]}"
        )
    print(f"plot {cmp['plot']}, results {args.out / 'results.json'} ({results['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
