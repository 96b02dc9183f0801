"""Success of the expert in every env at every randomisation preset, against the open-loop plan replay.

Per env id and preset: N seeded episodes (seeds S..S+N-1, ``--seed S``, default 0) of the expert (plan
tracked with feedback) and of the same plan replayed open loop (``feedback=False``), plus the naive
slide-under strike; success rate (the env's ``is_success``: soft catch held) with its Wilson 95 %
interval, landing spin, peak contact force, failure modes and the expert's act latency against the
10 ms control period.

    python benchmarks/expert_success.py [--episodes 100] [--envs dyngrasp/CatchLow-v0 ...]
        [--presets none default hard] [--policies expert open-loop slide-under]
        [--replan PERIOD [--replan-latency S]] [--episode-plan] [--ddp-gains] [--seed S]

``--replan`` re-plans the expert's approach in a receding horizon (``expert.replan``; rows named
``expert+replan``, with re-solve counts and solve times). ``--episode-plan`` plans every expert episode for
its own randomised object (``ExpertPolicy(episode_plan=True)``; rows ``expert+episode-plan``).
``--ddp-gains`` adds the FT-CDDP solution's feedback gains to the approach (``ExpertPolicy(ddp_gains=True)``,
``expert.tracking``; rows ``expert+ddp-gains``). ``--estimate-state on off`` runs the expert with and without
the state estimator (``ExpertPolicy(estimate_state=...)``, ``expert.estimation``; rows ``expert+estimator``
and ``expert+raw-obs``; default: each task's shipped setting, rows ``expert``).

Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json

import dyngrasp_env
from expert.policies import make_policy
from expert.rollout import evaluate


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--envs", nargs="*", default=list(dyngrasp_env.ENV_IDS))
    p.add_argument("--presets", nargs="*", default=["none", "default", "hard"])
    p.add_argument("--policies", nargs="*", default=["expert", "open-loop", "slide-under"])
    p.add_argument("--replan", type=float, default=None, metavar="PERIOD",
                   help="the expert re-plans its approach every PERIOD s (expert.replan)")
    p.add_argument("--replan-latency", type=float, default=None, metavar="S",
                   help="re-solves adopted S s after launch (default: PERIOD)")
    p.add_argument("--episode-plan", action="store_true",
                   help="the expert plans every episode for its own object (rows named expert+episode-plan)")
    p.add_argument("--ddp-gains", action="store_true",
                   help="the expert adds FT-CDDP's gains in the approach (rows named expert+ddp-gains)")
    p.add_argument("--estimate-state", nargs="+", choices=["on", "off"], default=None,
                   help="expert rows with the state estimator on and/or off (default: each task's setting)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (held-out checks: 100)")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args()
    replan = {} if a.replan is None else {"replan": True, "replan_period": a.replan,
                                          "replan_latency": a.replan_latency}
    if a.episode_plan:
        replan["episode_plan"] = True
    if a.ddp_gains:
        replan["ddp_gains"] = True
    variants = [(name, None) for name in a.policies if name != "expert" or a.estimate_state is None]
    if "expert" in a.policies and a.estimate_state is not None:
        i = a.policies.index("expert")
        variants[i:i] = [("expert", v == "on") for v in a.estimate_state]
    rows = []
    for env_id in a.envs:
        for preset in a.presets:
            for name, est in variants:
                kw = replan if name == "expert" else {}
                if est is not None:
                    kw = {**kw, "estimate_state": est}
                label = (name + ("+replan" if kw.get("replan") else "")
                         + ("+episode-plan" if kw.get("episode_plan") else "")
                         + ("+ddp-gains" if kw.get("ddp_gains") else "")
                         + ("" if est is None else "+estimator" if est else "+raw-obs"))
                try:
                    s, _ = evaluate(env_id, lambda env, n=name, kw=kw: make_policy(n, env, **kw), a.episodes,
                                    seed=a.seed, randomization=preset, policy_name=label,
                                    progress=not a.no_progress)
                    rows.append(s.to_dict())
                except RuntimeError as e:  # no plan (e.g. an infeasible task): say so, row without numbers
                    rows.append({"env_id": env_id, "randomization": preset, "policy": label, "error": str(e)})
    print(f"\n{'env id':24s} {'preset':8s} {'policy':20s} {'success':>9s} {'95% CI':>13s} "
          f"{'spin med':>8s} {'force med':>9s} {'lat p99':>8s}  failures")
    for r in rows:
        if "error" in r:
            print(f"{r['env_id']:24s} {r['randomization']:8s} {r['policy']:20s} {'—':>9s}  {r['error'][:60]}")
            continue
        lo, hi = r["success_ci95"]
        f = ", ".join(f"{k} {v}" for k, v in r["failures"].items())
        if r.get("replans"):
            rp = r["replans"]
            f += (f"  | re-plans {rp['adopted']}/{rp['launched']} adopted, {rp['late']} slower than "
                  f"{rp['latency_ms']:.0f} ms, solve median {rp['solve_median_ms'] or 0:.0f} ms")

        def g(v, fmt="{:.2f}"):
            return "—" if v is None else fmt.format(v)

        print(f"{r['env_id']:24s} {r['randomization']:8s} {r['policy']:20s} {100 * r['success_rate']:8.1f}% "
              f"{100 * lo:5.1f}–{100 * hi:5.1f}% {g(r['landing_spin_median']):>8s} "
              f"{g(r['peak_force_median'], '{:.1f}'):>9s} {g(r['latency_p99_ms']):>8s}  {f}")
    print(json.dumps({"benchmark": "expert_success", "episodes": a.episodes, "seed": a.seed, "rows": rows}))


if __name__ == "__main__":
    main()
