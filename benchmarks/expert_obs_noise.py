"""Where observation noise costs the expert its successes: in which phase, in which observation block.

The env's own noise (``RandomizationConfig.obs_noise_pos`` / ``obs_noise_vel``, 0.5 mm / 0.005 m/s at
``default``) goes into every observation. Here the env runs ``--randomization`` (``none`` by default: the
nominal scene, so only the noise varies) and :class:`ObservationNoise` adds N(0, σ²) noise of the same
kind to the observation the expert sees, but only

* ``first``: in the reset observation (where the expert locates the standing object, ``--block object-x``
  by default for this row), or
* while the env's ``info["phase"]`` is one of the row's phases (0 approach, 1 collide, 2 roll, 3 catch/hold),
  on one block of the observation (palm pose, object pose, relative pose, velocities, or all).

The noise of episode ``k`` is drawn from ``default_rng([seed_k, 7])`` (the same stream for every row), the
episodes are seeds ``--seed`` .. ``--seed + episodes − 1``. Each row runs with the object located by the
first observation and by the mean of its observations before the strike
(``ExpertPolicy(average_object_x=...)``).

    python benchmarks/expert_obs_noise.py --env dyngrasp/GraspHigh-v0 [--episodes 100] [--sd-pos 0.0005]
        [--sd-vel 0.005] [--rows first all approach collide+roll catch] [--no-progress]

``--sweep MM [MM ...]`` instead runs the noise sweep of issue 25: the env's own observation noise set to each
position sd (mm; the velocity sd 10 times it per second, the presets' ratio) on ``--randomization``'s
scene, the expert without and with its state estimator (``ExpertPolicy(estimate_state=...)``, which reads
the noise from the env's spec), each over the same seeds:

    python benchmarks/expert_obs_noise.py --env dyngrasp/GraspHigh-v0 --sweep 0 0.25 0.5 1 2 [--episodes 100]

Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from typing import Any

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dyngrasp_env  # noqa: F401  (registers the env ids)
from dyngrasp_eval.episodes import run_episode, wilson_interval
from expert.policy import ExpertPolicy

BLOCKS: dict[str, tuple[int, ...]] = {
    "all": tuple(range(18)), "palm": (0, 1, 2), "object": (6, 7, 8), "object-x": (6,),
    "relative": (12, 13, 14), "velocities": (3, 4, 5, 9, 10, 11, 15, 16, 17),
}
"""Observation indices per block (``DynGraspEnv``'s layout: palm pose 0–2, palm velocity 3–5, object pose
6–8, object velocity 9–11, relative pose 12–14, relative velocity 15–17)."""

_VEL = frozenset((3, 4, 5, 9, 10, 11, 15, 16, 17))

ROWS: dict[str, tuple[str, tuple[int, ...] | None]] = {
    "first": ("object-x", None), "all": ("all", (0, 1, 2, 3)), "approach": ("all", (0,)),
    "collide+roll": ("all", (1, 2)), "catch": ("all", (3,)),
    "collide+roll:palm": ("palm", (1, 2)), "collide+roll:object": ("object", (1, 2)),
    "collide+roll:relative": ("relative", (1, 2)), "collide+roll:velocities": ("velocities", (1, 2)),
}
"""Row name → (block, phases); phases ``None``: the reset observation only."""


class ObservationNoise(gym.Wrapper):
    """Add N(0, σ²) to ``block`` of the observation in ``phases`` (``None``: the reset observation only);
    positions get ``sd_pos`` (m, rad), velocities ``sd_vel``. The noise of an episode is drawn from
    ``default_rng([seed, 7])``, ``seed`` that of its reset."""

    def __init__(self, env: gym.Env, block: str, phases: tuple[int, ...] | None, sd_pos: float,
                 sd_vel: float) -> None:
        super().__init__(env)
        if block not in BLOCKS:
            raise ValueError(f"unknown block {block!r}; valid: {sorted(BLOCKS)}")
        if not (np.isfinite(sd_pos) and np.isfinite(sd_vel) and sd_pos >= 0 and sd_vel >= 0):
            raise ValueError(f"noise sd must be finite and >= 0, got sd_pos={sd_pos!r}, sd_vel={sd_vel!r}")
        idx = np.array(BLOCKS[block])
        self._idx = idx
        self._sd = np.array([sd_vel if i in _VEL else sd_pos for i in idx])
        self._phases = phases
        self._rng = np.random.default_rng(0)

    def _noisy(self, obs: np.ndarray, on: bool) -> np.ndarray:
        eps = self._rng.standard_normal(len(self._idx))  # drawn every step: one stream whatever the row
        if not on:
            return obs
        out = obs.copy()
        out[self._idx] += self._sd * eps
        return out

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._rng = np.random.default_rng([0 if seed is None else seed, 7])
        return self._noisy(obs, self._phases is None or info["phase"] in self._phases), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        on = self._phases is not None and info["phase"] in self._phases
        return self._noisy(obs, on), reward, terminated, truncated, info


def run_row(env_id: str, randomization: str, row: str, sd_pos: float, sd_vel: float, episodes: int,
            seed: int, average: bool, progress: bool = True) -> tuple[int, Counter]:
    """Successes and failure modes of the expert over ``episodes`` seeded episodes with ``row``'s noise."""
    block, phases = ROWS[row]
    env = ObservationNoise(gym.make(env_id, randomization=randomization), block, phases, sd_pos, sd_vel)
    return _score(env, ExpertPolicy(env, average_object_x=average), episodes, seed,
                  f"{row} mean={average}", progress)


def _score(env: gym.Env, policy: ExpertPolicy, episodes: int, seed: int, desc: str,
           progress: bool) -> tuple[int, Counter]:
    """Successes and failure modes of ``policy`` on seeds ``seed`` .. ``seed + episodes - 1``; closes ``env``.
    """
    wins, failures = 0, Counter()
    for k in tqdm(range(episodes), desc=desc, unit="ep", leave=False, disable=not progress):
        res = run_episode(env, policy, seed + k)
        wins += res.success
        if not res.success:
            failures[res.failure] += 1
    env.close()
    return wins, failures


def run_sweep(env_id: str, randomization: str, sd_mm: list[float], episodes: int, seed: int,
              progress: bool = True) -> list[dict[str, Any]]:
    """``--sweep``: successes of the expert without and with the state estimator at each noise sd (mm)."""
    rows = []
    for mm in sd_mm:
        noise = {"preset": randomization, "obs_noise_pos": mm / 1000.0, "obs_noise_vel": mm / 100.0}
        row: dict[str, Any] = {"sd_pos_mm": mm, "sd_vel_mm_s": 10.0 * mm}
        for key, est in (("raw", False), ("estimator", True)):
            env = gym.make(env_id, randomization=noise)
            wins, failures = _score(env, ExpertPolicy(env, estimate_state=est), episodes, seed,
                                    f"{mm:g} mm {key}", progress)
            row[key] = {"successes": wins, "ci95": list(wilson_interval(wins, episodes)),
                        "failures": dict(failures.most_common())}
        rows.append(row)
    return rows


def print_sweep(env_id: str, randomization: str, episodes: int, seed: int,
                rows: list[dict[str, Any]]) -> None:
    print(f"\n{env_id}, randomization={randomization!r} with its observation noise set to each row's sd; "
          f"seeds {seed}..{seed + episodes - 1}")
    print("| noise sd (mm, mm/s) | raw observation | 95 % CI | state estimator | 95 % CI "
          "| failures (raw / estimator) |")
    print("|---|---:|---:|---:|---:|---|")
    for r in rows:
        a, b = r["raw"], r["estimator"]
        fa = ", ".join(f"{k} {v}" for k, v in a["failures"].items()) or "—"
        fb = ", ".join(f"{k} {v}" for k, v in b["failures"].items()) or "—"
        print(f"| {r['sd_pos_mm']:g}, {r['sd_vel_mm_s']:g} | {a['successes']}/{episodes} | "
              f"{100 * a['ci95'][0]:.0f}–{100 * a['ci95'][1]:.0f} % | {b['successes']}/{episodes} | "
              f"{100 * b['ci95'][0]:.0f}–{100 * b['ci95'][1]:.0f} % | {fa} / {fb} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/GraspHigh-v0")
    p.add_argument("--randomization", default="none")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sd-pos", type=float, default=0.0005, help="position noise sd (m, rad); default's")
    p.add_argument("--sd-vel", type=float, default=0.005, help="velocity noise sd (m/s, rad/s); default's")
    p.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    p.add_argument("--sweep", type=float, nargs="+", metavar="MM", default=None,
                   help="the env's own noise at each position sd (mm), the expert without and with its "
                        "estimator")
    p.add_argument("--no-progress", action="store_true")
    args = p.parse_args(argv)
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    t0 = time.perf_counter()
    if args.sweep is not None:
        if not all(np.isfinite(v) and v >= 0 for v in args.sweep):
            p.error(f"--sweep sd must be finite and >= 0, got {args.sweep}")
        rows = run_sweep(args.env, args.randomization, args.sweep, args.episodes, args.seed,
                         not args.no_progress)
        print_sweep(args.env, args.randomization, args.episodes, args.seed, rows)
        print(json.dumps({"benchmark": "expert_obs_noise_sweep", "env": args.env,
                          "randomization": args.randomization, "episodes": args.episodes, "seed": args.seed,
                          "rows": rows, "wall_s": time.perf_counter() - t0}))
        return 0
    rows = []
    for row in args.rows:
        out: dict[str, Any] = {"row": row, "block": ROWS[row][0], "phases": ROWS[row][1]}
        for average in (False, True):
            wins, failures = run_row(args.env, args.randomization, row, args.sd_pos, args.sd_vel,
                                     args.episodes, args.seed, average, not args.no_progress)
            key = "mean" if average else "first"
            out[key] = {"successes": wins, "ci95": list(wilson_interval(wins, args.episodes)),
                        "failures": dict(failures.most_common())}
        rows.append(out)
    print(f"\n{args.env}, randomization={args.randomization!r}, + observation noise N(0, {args.sd_pos:g}² m) "
          f"on positions, N(0, {args.sd_vel:g}²) on velocities, where each row says; seeds {args.seed}.."
          f"{args.seed + args.episodes - 1}")
    print("| row | block | phases | object x: first observation | mean of the observations "
          "| failures (first / mean) |")
    print("|---|---|---|---:|---:|---|")
    for r in rows:
        ph = "reset" if r["phases"] is None else " ".join(map(str, r["phases"]))
        f1 = ", ".join(f"{k} {v}" for k, v in r["first"]["failures"].items()) or "—"
        f2 = ", ".join(f"{k} {v}" for k, v in r["mean"]["failures"].items()) or "—"
        print(f"| {r['row']} | {r['block']} | {ph} | {r['first']['successes']}/{args.episodes} | "
              f"{r['mean']['successes']}/{args.episodes} | {f1} / {f2} |")
    print(json.dumps({"benchmark": "expert_obs_noise", "env": args.env, "randomization": args.randomization,
                      "episodes": args.episodes, "seed": args.seed, "sd_pos": args.sd_pos,
                      "sd_vel": args.sd_vel, "rows": rows, "wall_s": time.perf_counter() - t0}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
