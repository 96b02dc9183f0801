"""Cold FT-CDDP solves of every feasible Table I task from its default guess and from seeded perturbations
of it: how often the solver converges, not how one path happens to go.

Start 0 is the default guess (:func:`expert.ocp.initial_guess`); start ``s > 0`` adds
``--scale * N(0, 1) * (1 + |u|)`` to every control (states kept, so the start has defects) with the
generator seeded by ``s``. Each solve uses ``SolverOptions()`` on the compiled OCP; the table gives status,
iterations, factorisations per iteration and ms per iteration (wall time of the solve).

    OPENBLAS_NUM_THREADS=1 python benchmarks/plan_robustness.py [--tasks ...] [--starts 4] [--scale 0.01]
        [--json]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from tqdm import tqdm

from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json
from expert.ocp import build_ocp, initial_guess, to_solver_problem
from expert.solver import FTCDDP, SolverOptions


def perturbed(U: list[np.ndarray], start: int, scale: float) -> list[np.ndarray]:
    """The default controls (start 0) or their seeded perturbation."""
    if start == 0:
        return U
    rng = np.random.default_rng(start)
    return [u + scale * rng.standard_normal(u.shape) * (1.0 + np.abs(u)) for u in U]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=[t for t in TASKS if t != "grasp-exp"])
    ap.add_argument("--starts", type=int, default=4, help="perturbed starts a task, beside the default")
    ap.add_argument("--scale", type=float, default=0.01, help="relative size of the control perturbation")
    ap.add_argument("--json", action="store_true", help="stdout: one JSON document, nothing else")
    a = ap.parse_args()
    if a.starts < 0 or not a.scale > 0:
        ap.error(f"--starts must be >= 0 and --scale > 0, got {a.starts}, {a.scale}")
    for t in a.tasks:
        get_task(t)
    rows = []
    jobs = [(t, s) for t in a.tasks for s in range(a.starts + 1)]
    problems = {}
    solver = FTCDDP(SolverOptions())
    for task, start in tqdm(jobs, desc="plan_robustness", file=sys.stderr):
        if task not in problems:
            ocp = build_ocp(get_task(task))
            X, U, T = initial_guess(ocp)
            problems[task] = (to_solver_problem(ocp, durations=T, jit=True), X, U)
            solver.solve(problems[task][0], init=(X, U))  # untimed: kernels and caches warm
        problem, X, U = problems[task]
        r = solver.solve(problem, init=(X, perturbed(U, start, a.scale)))
        n = max(r.iterations, 1)
        rows.append(
            {
                "task": task,
                "start": start,
                "status": r.status.value,
                "iterations": r.iterations,
                "cost": r.cost,
                "factorizations_per_iteration": r.factorizations / n,
                "ms_per_iteration": 1e3 * r.solve_time_s / n,
            }
        )
    ok = [r for r in rows if r["status"] == "converged"]
    summary = {
        "converged": len(ok),
        "solves": len(rows),
        "median_iterations": float(np.median([r["iterations"] for r in ok])) if ok else None,
        "factorizations_per_iteration": float(np.mean([r["factorizations_per_iteration"] for r in rows])),
        "median_ms_per_iteration": float(np.median([r["ms_per_iteration"] for r in rows])),
    }
    doc = {"benchmark": "plan_robustness", "scale": a.scale, "starts": a.starts, "rows": rows, **summary}
    if a.json:
        print_json(doc)
        return
    print("| task | start | status | iterations | cost | factorisations / it | ms / it |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {r['start']} | {r['status']} | {r['iterations']} | {r['cost']:.6f} "
            f"| {r['factorizations_per_iteration']:.2f} | {r['ms_per_iteration']:.2f} |"
        )
    print(
        f"\nconverged {summary['converged']} / {summary['solves']}, median iterations "
        f"{summary['median_iterations']}, factorisations per iteration "
        f"{summary['factorizations_per_iteration']:.2f}, median ms per iteration "
        f"{summary['median_ms_per_iteration']:.2f}"
    )
    print_json(doc)


if __name__ == "__main__":
    main()
