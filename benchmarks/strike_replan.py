"""The flight plan re-planned at the strike, against the same plan replayed open loop.

Per task (flight model, IPOPT), three policies on the same seeds at 1 ms control: ``plan-replay`` (the plan
open loop, :class:`expert.replay.PlanReplay`), ``strike-replan/ideal`` (one re-plan from the measured
post-strike state, adopted at once: the solve takes no simulated time, an upper bound),
``strike-replan/5ms`` and ``/10ms`` (made from the state predicted that far ahead and adopted then) and
``strike-replan/measured`` (adopted after its measured solve time: what a real-time loop would get);
:class:`expert.strike_replan.StrikeReplanReplay`. The nominal episode (``none``) and ``--episodes``
held-out seeds per randomised preset, with Wilson 95 % intervals, and for the nominal episode the re-plan's
solve time, IPOPT iterations and start relaxation.

    OPENBLAS_NUM_THREADS=1 python benchmarks/strike_replan.py [--tasks ...] [--episodes 20] [--seed 3000]
        [--presets default] [--json]

Prints a table and a JSON line (``--json``: one JSON document on stdout only); progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys

import gymnasium as gym

import dyngrasp_env  # noqa: F401
from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json
from expert.plan import plan
from expert.replay import PlanReplay
from expert.rollout import evaluate
from expert.strike_replan import StrikeReplanner, StrikeReplanReplay

REPLAY_ENV = {"frame_skip": 1, "max_episode_steps": 1500}
POLICIES = {"plan-replay": None, "strike-replan/ideal": 0.0, "strike-replan/5ms": 0.005,
            "strike-replan/10ms": 0.01, "strike-replan/measured": None}
"""Latency per policy (s): the re-plan is made at the event from the state predicted that far ahead and
adopted then (10 ms: the env's own control period); ``measured``: adopted after its measured solve time."""


def _factory(name: str, res, replanner):
    if name == "plan-replay":
        return lambda env: PlanReplay(env, res)
    return lambda env: StrikeReplanReplay(env, res, latency=POLICIES[name], replanner=replanner)


def _nominal(env_id: str, name: str, res, replanner) -> dict:
    env = gym.make(env_id, **REPLAY_ENV)
    policy = _factory(name, res, replanner)(env)
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(policy.act(obs, info))
        done = term or trunc
    rp = getattr(policy, "replan", None)
    return {"success": bool(info["is_success"]), "failure": env.unwrapped.failure_name,
            "landing_spin": info.get("landing_spin"), "replan": rp.to_json() if rp else None}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=[t for t in TASKS if t != "grasp-exp"],
                   help="Table I tasks (grasp-exp has no flight plan)")
    p.add_argument("--episodes", type=int, default=20, help="held-out episodes per randomised preset")
    p.add_argument("--seed", type=int, default=3000,
                   help="first held-out seed (the settings were chosen on 2000-2011)")
    p.add_argument("--presets", nargs="*", default=["default"], help="randomised presets")
    p.add_argument("--json", action="store_true", help="stdout: one JSON document")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    a = p.parse_args()
    for t in a.tasks:
        get_task(t)  # an unknown name fails before any work
    if a.episodes < 0:
        p.error(f"--episodes must be >= 0, got {a.episodes}")
    rows = []
    for task in a.tasks:
        env_id = get_task(task).env_id
        res = plan(task, solver="ipopt", contact_model="flight")
        print(f"{task}: plan {res.status}", file=sys.stderr)
        if res.status != "converged":
            rows.append({"task": task, "plan_status": str(res.status)})
            continue
        replanner = StrikeReplanner(res)
        for name in POLICIES:
            n = _nominal(env_id, name, res, replanner)
            rows.append({"task": task, "randomization": "none", "policy": name, "episodes": 1,
                         "successes": int(n["success"]),
                         "failures": {} if n["success"] else {n["failure"]: 1},
                         "landing_spin": n["landing_spin"], "replan": n["replan"]})
            for preset in a.presets if a.episodes else ():
                s, _ = evaluate(env_id, _factory(name, res, replanner), a.episodes, seed=a.seed,
                                randomization=preset, env_kwargs=REPLAY_ENV, policy_name=name,
                                progress=not a.no_progress)
                rows.append({"task": task, "randomization": preset, "policy": name, "episodes": s.episodes,
                             "successes": s.successes, "success_ci": list(s.success_ci95),
                             "failures": s.failures, "landing_spin_median": s.landing_spin_median})
    doc = {"benchmark": "strike_replan", "seed": a.seed, "episodes": a.episodes, "rows": rows}
    if a.json:
        print_json(doc)
        return
    print(f"{'task':11s} {'preset':8s} {'policy':24s} {'success':>10s}  {'solve s':>7s} {'relax':>6s}"
          "  failures")
    for r in rows:
        if "policy" not in r:
            print(f"{r['task']:11s} no plan ({r['plan_status']})")
            continue
        rp = r.get("replan") or {}
        st, rx = rp.get("solve_time_s"), rp.get("start_relaxation")
        print(f"{r['task']:11s} {r['randomization']:8s} {r['policy']:24s} "
              f"{r['successes']:4d}/{r['episodes']:<5d}"
              f"  {st if st is None else round(st, 3)!s:>7s} {rx if rx is None else round(rx, 2)!s:>6s}"
              f"  {json.dumps(r['failures'])}")
    print(json.dumps(doc, default=str))


if __name__ == "__main__":
    main()
