"""Tune the expert's feedback-law gains for one env id by random search, on tuning seeds only.

The law of :class:`expert.ExpertPolicy` has a dozen gains (closing speed, tilt and spin limits, slide,
gap closing, landing tolerance). This script draws ``--random`` configurations log-uniformly from
:data:`SPACE`, then perturbs the best ones ``--local`` times (log-normal, σ = 0.2), scoring each by
the number of successes on ``--episodes`` episodes with seeds ``--seed .. --seed + episodes − 1``
under ``--randomization`` (default seeds 1000.., disjoint from the 0..99 that
``benchmarks/expert_success.py`` reports). The best configuration is re-scored on the held-out seeds
0..``--holdout`` − 1 next to the policy as shipped (DEFAULT_GAINS + the env's TUNED_GAINS), so the
selection bias of the search is visible. A configuration that loses the nominal (deterministic)
episode scores −1 unless ``--allow-nominal-loss``. ``--set GAIN=VALUE`` holds a gain outside the search
space fixed (in the trials and in the shipped policy's re-score), e.g. ``strike_hold=0.01``;
``--space GAIN=LO:HI`` searches a further gain (or another range of one in :data:`SPACE`), e.g.
``approach_speed=0.3:1.0``; ``--start JSON`` makes a given configuration (a dict of gains, e.g. another
task's ``TUNED_GAINS``) the first trial, so the local search can start from it (searched gains it leaves
out start at the shipped policy's value where it has one).
Prints a table and one JSON line (``--out`` also writes the trials as JSON lines).

    python benchmarks/tune_expert.py --env dyngrasp/CatchLow-v0 --random 150 --local 120
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dyngrasp_env.tasks import get_task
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


def score(env_id: str, kw: dict[str, float], episodes: int, seed: int, randomization: str) -> int:
    summary, _ = evaluate(env_id, lambda e: ExpertPolicy(e, **kw), episodes, seed=seed,
                          randomization=randomization, progress=False)
    return summary.successes


def nominal_ok(env_id: str, kw: dict[str, float]) -> bool:
    """Does the configuration still catch the nominal (deterministic) episode?"""
    summary, _ = evaluate(env_id, lambda e: ExpertPolicy(e, **kw), 1, seed=0, randomization="none",
                          progress=False)
    return summary.successes == 1


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--randomization", default="default")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=1000, help="first tuning seed")
    p.add_argument("--random", type=int, default=150, help="random configurations")
    p.add_argument("--local", type=int, default=120, help="perturbations of the best")
    p.add_argument("--holdout", type=int, default=100, help="held-out seeds 0..N-1 for the final check")
    p.add_argument("--search-seed", type=int, default=1)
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
    a = p.parse_args(argv)
    if a.seed < a.holdout:
        p.error(f"--seed {a.seed} overlaps the held-out seeds 0..{a.holdout - 1}")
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
    rng = np.random.default_rng(a.search_seed)
    trials: list[tuple[int, dict[str, float]]] = []

    def draw() -> dict[str, float]:
        return {k: float(math.exp(rng.uniform(math.log(lo), math.log(hi)))) for k, (lo, hi) in space.items()}

    def perturb(kw: dict[str, float]) -> dict[str, float]:
        return {k: float(v * math.exp(rng.normal(0.0, 0.2))) for k, v in kw.items()}

    out = a.out.open("w") if a.out else None
    bar = tqdm(total=a.random + a.local, desc=f"tuning {a.env}", file=sys.stderr)
    for i in range(a.random + a.local):
        if i == 0 and a.start is not None:
            # a searched gain the start leaves out starts at the shipped policy's value (else the
            # local search, which perturbs the start's gains, would never move it)
            kw = {**{k: float(shipped[k]) for k in space if isinstance(shipped.get(k), (int, float))},
                  **{k: float(v) for k, v in a.start.items()}}
        elif i < a.random:
            kw = draw()
        else:
            pool = sorted(trials, key=lambda t: -t[0])[:3]
            kw = perturb(pool[int(rng.integers(len(pool)))][1])
        kw = {**kw, **fixed}
        k = score(a.env, kw, a.episodes, a.seed, a.randomization)
        if not a.allow_nominal_loss and k > 0 and not nominal_ok(a.env, kw):
            k = -1  # the nominal target comes first
        trials.append((k, kw))
        if out:
            out.write(json.dumps({"trial": i, "successes": k, "kwargs": kw}) + "\n")
        bar.update()
        bar.set_postfix(best=max(t[0] for t in trials))
    bar.close()
    best_k, best = max(trials, key=lambda t: t[0])
    cur_tune = score(a.env, fixed, a.episodes, a.seed, a.randomization)
    cur_hold = score(a.env, fixed, a.holdout, 0, a.randomization)
    best_hold = score(a.env, best, a.holdout, 0, a.randomization)
    print(f"\n{a.env}, randomization={a.randomization}")
    print(f"{'policy':<18}{'tuning seeds':>16}{'held-out seeds':>18}")
    if fixed:
        print(f"(fixed in every row: {fixed})")
    print(f"{'policy as shipped':<18}{cur_tune:>10}/{a.episodes:<5}{cur_hold:>12}/{a.holdout}")
    print(f"{'best of search':<18}{best_k:>10}/{a.episodes:<5}{best_hold:>12}/{a.holdout}")
    print("best kwargs:", {k: round(v, 4) for k, v in best.items()})
    row = {"benchmark": "tune_expert", "env": a.env, "randomization": a.randomization,
           "tuning_seeds": [a.seed, a.seed + a.episodes - 1], "trials": len(trials), "fixed": fixed,
           "space": {k: list(v) for k, v in space.items() if SPACE.get(k) != v},
           "current": {"tuning": cur_tune, "holdout": cur_hold},
           "best": {"tuning": best_k, "holdout": best_hold, "kwargs": best}, "holdout_episodes": a.holdout}
    print(json.dumps(row))
    return row


if __name__ == "__main__":
    main()
