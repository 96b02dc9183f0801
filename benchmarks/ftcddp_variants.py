"""FT-CDDP on the five feasible Table I OCPs with plan's settings and one option changed (diagnosis).

    PYTHONPATH=. python benchmarks/ftcddp_variants.py --hessian exact [--set mu_min=1e-4 ...] [--tasks ...]

``--start ipopt``: from IPOPT's states and controls (no duals) at IPOPT's durations instead of the shared
initial guess.  Violation: the worst named block of ``expert.plan.constraint_report`` (dynamics, resets,
constraints).
"""

from __future__ import annotations

import argparse
import ast

import numpy as np

from expert.ocp import build_ocp, initial_guess, solve_ipopt, to_solver_problem
from expert.plan import constraint_report
from expert.solver import FTCDDP, SolverOptions

TASKS = ("catch-high", "grasp-high", "catch-exp", "catch-low", "grasp-low")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--hessian", default="gauss_newton", choices=("gauss_newton", "exact"))
    ap.add_argument("--set", nargs="*", default=[], help="extra SolverOptions as name=value")
    ap.add_argument("--tasks", nargs="*", default=list(TASKS), choices=TASKS)
    ap.add_argument("--start", default="guess", choices=("guess", "ipopt"))
    a = ap.parse_args()
    extra = {k: ast.literal_eval(v) for k, v in (s.split("=", 1) for s in a.set)}
    for task in a.tasks:
        ocp = build_ocp(task)
        Xs, Us, Ts = initial_guess(ocp)
        if a.start == "ipopt":
            ri = solve_ipopt(ocp)
            Xs, Us = ri.xs, ri.us
            Ts = [min(max(d, p.t_min), p.t_max) for d, p in zip(ri.durations, ocp.phases, strict=True)]
        prob = to_solver_problem(ocp, durations=np.asarray(Ts, dtype=float))
        opts = {  # plan's FT-CDDP settings (expert/plan.py)
            "max_iterations": 1000,
            "hessian": a.hessian,
            "mu0": 1e-2,
            "al_schedule": "powell",
            "active_margin": 1.0,
            "max_inner_iterations": 50,
            "outer_reset_reg": True,
            **extra,
        }
        r = FTCDDP(SolverOptions(**opts)).solve(prob, init=(Xs, Us))
        viol = max(v for _, v in constraint_report(ocp, r.xs, r.us, r.durations))
        print(
            f"{task}: {r.status.value} it {r.iterations} t {r.solve_time_s:.1f}s J {r.cost:.6f} "
            f"viol {viol:.1e} kkt {r.stationarity:.1e} gap0 {r.history[0].gap:.1e}",
            flush=True,
        )


if __name__ == "__main__":
    main()
