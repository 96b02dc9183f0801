"""Solve time and iterations of every Table I task: FT-CDDP and the same OCP transcribed for IPOPT.

Both solvers see the same casadi expressions (dynamics, costs, constraints, bounds, free durations)
and start from the same initial guess. Prints a markdown table and one JSON line.

    PYTHONPATH=. python benchmarks/plan_tasks.py [--max-iterations 1000] [--tasks catch-low ...]
"""

from __future__ import annotations

import argparse
import json
import math

from dyngrasp_env.tasks import TASKS
from expert.plan import plan


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--tasks", nargs="*", default=list(TASKS))
    ap.add_argument("--max-iterations", type=int, default=1000, help="FT-CDDP iteration cap (plan's)")
    a = ap.parse_args()
    rows = []
    for name in a.tasks:
        ri = plan(name, solver="ipopt")
        rd = plan(name, solver="ftcddp", max_iterations=a.max_iterations)
        rows.append(
            {
                "task": name,
                "ipopt": _pick(ri, "violated_constraint"),
                "ftcddp": _pick(rd, "message", "polish_newton_steps"),
                "cost_rel_diff": (rd.cost - ri.cost) / abs(ri.cost)
                if ri.status == rd.status == "converged"
                else None,
                "time_ratio_ftcddp_over_ipopt": rd.solve_time_s / ri.solve_time_s,
            }
        )
        r = rows[-1]
        print(
            f"{name}: IPOPT {ri.status} {ri.iterations} it {ri.solve_time_s:.2f}s J={ri.cost:.4f} | "
            f"FT-CDDP {rd.status} {rd.iterations} it {rd.solve_time_s:.2f}s J={rd.cost:.4f} "
            f"viol {max(rd.max_eq_violation, rd.max_ineq_violation):.1e}",
            flush=True,
        )
    print()
    print(
        "| task | IPOPT status | it | time (s) | cost | FT-CDDP status | AL it + Newton | time (s) | cost "
        "| max viol | time ratio |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        i, d = r["ipopt"], r["ftcddp"]
        print(
            f"| {r['task']} | {i['status']} | {i['iterations']} | {i['solve_time_s']:.2f} "
            f"| {i['cost']:.4f} | "
            f"{d['status']} | {d['iterations']} + {d['polish_newton_steps'] or 0} | {d['solve_time_s']:.2f} "
            f"| {d['cost']:.4f} | "
            f"{max(d['max_eq_violation'], d['max_ineq_violation']):.1e} "
            f"| {r['time_ratio_ftcddp_over_ipopt']:.1f} |"
        )
    print(json.dumps(_finite({"benchmark": "plan_tasks", "rows": rows}), allow_nan=False))


_SUMMARY_KEYS = ("status", "iterations", "cost", "solve_time_s", "phase_end_times", "max_eq_violation",
                 "max_ineq_violation")


def _pick(res, *extra: str) -> dict:
    """The summary fields of a plan result (and ``extra`` ones) from its JSON form."""
    js = res.to_json()
    return {k: js.get(k) for k in (*_SUMMARY_KEYS, *extra)}


def _finite(obj):
    """NaN/inf (e.g. the cost of a solve that never ran) → null, so strict JSON readers accept the line."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


if __name__ == "__main__":
    main()
