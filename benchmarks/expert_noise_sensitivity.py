"""How much action noise the expert's successes survive (why residual RL sees no successes, issue 6).

The expert acts in the env with i.i.d. Gaussian noise of standard deviation ``sd`` (in action units,
the range is [-1, 1]) added to every action component, clipped to the action space — the same kind
of perturbation a residual learner's exploration adds. For scale, a residual SAC with
``residual.scale`` s and ``residual.log_std_init`` l explores with about s · e^l in action units at its
start (0.3 · e^-1.5 ≈ 0.067 for ``training/configs/sac.yaml``). Episodes are the residual benchmark's
test seeds (``training.envs.eval_test_seed``), so the ``sd = 0`` column is its "expert alone" row.

    python benchmarks/expert_noise_sensitivity.py --env dyngrasp/CatchLow-v0 --randomization hard
    python benchmarks/expert_noise_sensitivity.py --phases 1 2 --sd 0.01 0.03   # noise in collide/roll only

``--phases`` adds the noise only while the env's ``info["phase"]`` (0 approach, 1 collide, 2 roll,
3 catch/hold) is one of those given: what a residual gated by ``residual.phases`` explores with.
``--kind constant`` adds one offset per episode (drawn at its reset) instead: what a trained residual's
systematic error does. ``--observe`` tells the expert the applied action after every step
(:meth:`expert.ExpertPolicy.observe_applied_action`, as the residual wrapper does), ``--palm-only`` leaves
strategy II's finger command alone.

    python benchmarks/expert_noise_sensitivity.py --env dyngrasp/GraspLow-v0 --phases 1 2 --palm-only \
        --sd 0 0.006 --kind constant [--observe]

Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dyngrasp_env  # noqa: F401  (registers the env ids)
from dyngrasp_env.envs.base import FAILURES
from dyngrasp_eval.episodes import wilson_interval
from expert.policy import ExpertPolicy
from training.envs import eval_test_seed


def success_under_noise(
    env_id: str, randomization: str, sd: float, episodes: int, noise_seed: int, channel: int | None = None,
    phases: list[int] | None = None, kind: str = "white", observe: bool = False, palm_only: bool = False,
) -> tuple[int, Counter]:
    """Successes and failure modes of the expert over ``episodes`` test-seed episodes with N(0, sd²)
    action noise (on every component, the palm's three, or only component ``channel``; in every phase, or
    only in ``phases``; drawn every step, ``kind="white"``, or once per episode, ``"constant"``), the
    expert told the applied action or not (``observe``)."""
    if kind not in ("white", "constant"):
        raise ValueError(f"kind {kind!r}: expected 'white' or 'constant'")
    env = gym.make(env_id, randomization=randomization)
    policy = ExpertPolicy(env)
    rng = np.random.default_rng(noise_seed)
    rng_offset = np.random.default_rng([noise_seed, 1])  # its own stream: the white stream is unchanged
    low, high = env.action_space.low, env.action_space.high
    mask = np.ones(env.action_space.shape)
    if channel is not None:
        if not 0 <= channel < mask.size:
            raise ValueError(f"--channel {channel}: the action has components 0..{mask.size - 1}")
        mask = np.zeros_like(mask)
        mask[channel] = 1.0
    if palm_only:
        mask[3:] = 0.0
    wins, failures = 0, Counter()
    for k in tqdm(range(episodes), desc=f"sd {sd:g}", unit="ep", leave=False):
        obs, info = env.reset(seed=eval_test_seed(k))
        policy.reset(obs, info)
        offset = sd * mask * rng_offset.standard_normal(mask.shape)  # kind "constant": one per episode
        while True:
            a = policy.act(obs, info)
            noise = sd * mask * rng.standard_normal(a.shape)  # drawn every step: same stream for any phases
            if phases is None or info["phase"] in phases:
                a = a + (noise if kind == "white" else offset)
            a = np.clip(a, low, high).astype(a.dtype)
            obs, _, terminated, truncated, info = env.step(a)
            if observe:
                policy.observe_applied_action(a)
            if terminated or truncated:
                break
        wins += bool(info["is_success"])
        if not info["is_success"]:
            failures[FAILURES[info["failure"]]] += 1
    env.close()
    return wins, failures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--randomization", default="hard")
    p.add_argument("--sd", type=float, nargs="+", default=[0.0, 0.002, 0.005, 0.01, 0.02, 0.05])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--noise-seed", type=int, default=0)
    p.add_argument("--channel", type=int, default=None, help="noise on this action component only (0 = v_x)")
    p.add_argument("--phases", type=int, nargs="+", default=None,
                   help="noise only in these env phases (0 approach, 1 collide, 2 roll, 3 catch/hold)")
    p.add_argument("--kind", choices=["white", "constant"], default="white",
                   help="noise drawn every step (white) or one offset per episode (constant)")
    p.add_argument("--observe", action="store_true",
                   help="tell the expert the applied action after each step (as the residual wrapper does)")
    p.add_argument("--palm-only", action="store_true", help="leave strategy II's finger command unperturbed")
    args = p.parse_args(argv)
    if any(not np.isfinite(s) or s < 0 for s in args.sd):
        p.error(f"--sd values must be finite and >= 0, got {args.sd}")
    t0 = time.perf_counter()
    rows = []
    for sd in args.sd:
        wins, failures = success_under_noise(
            args.env, args.randomization, sd, args.episodes, args.noise_seed, args.channel, args.phases,
            args.kind, args.observe, args.palm_only,
        )
        lo, hi = wilson_interval(wins, args.episodes)
        rows.append({"sd": sd, "successes": wins, "episodes": args.episodes, "ci95": [lo, hi],
                     "failures": dict(failures.most_common())})
    where = "every component" if args.channel is None else f"component {args.channel}"
    if args.palm_only:
        where += " of the palm"
    when = "every phase" if args.phases is None else f"phases {args.phases}"
    told = "told the applied action" if args.observe else "not told the applied action"
    print(f"\n{args.env}, randomization={args.randomization!r}, expert + N(0, sd²) {args.kind} noise on "
          f"{where}, {when}, {told}")
    print("| noise sd (action units) | success | Wilson 95 % | failures |")
    print("|---:|---:|---|---|")
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items())
        print(f"| {r['sd']:g} | {r['successes']}/{r['episodes']} | {r['ci95'][0]:.0%}–{r['ci95'][1]:.0%} "
              f"| {fails} |")
    out = {"benchmark": "expert_noise_sensitivity", "env": args.env, "randomization": args.randomization,
           "noise_seed": args.noise_seed, "channel": args.channel, "phases": args.phases, "kind": args.kind,
           "observe": args.observe, "palm_only": args.palm_only, "rows": rows,
           "wall_s": time.perf_counter() - t0}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
