"""Cold solves of every Table I task: FT-CDDP against IPOPT on the same OCP from the same guess.

Both solvers see the same casadi expressions (dynamics, costs, constraints, bounds, free durations) and
start from the task's default initial guess (:func:`expert.ocp.initial_guess`). Each solve is timed best
of ``--repeats`` after one untimed warm-up (numba and casadi compilation are excluded; FT-CDDP evaluates
the compiled OCP, IPOPT the ``expand``-ed SX graph and, in the last columns, the MX graph that the
benchmarks before 2026-12-21 used). A second table fixes the durations at IPOPT's
optimum (the fixed-duration OCP of the ProxDDP reference: 135 iterations, 0.23 s cold).

IPOPT's cost is also given "at feasibility" (``IpoptResult.cost_at_feasibility``: J + Σλr for the
residuals r its bound relaxation leaves); FT-CDDP's relative cost difference is given against both. The
first-order correction holds where IPOPT's multipliers are meaningful; where LICQ fails they are not
unique and can reach 1e8, and the correction is then an overestimate (e.g. catch-high with fixed
durations).

    OPENBLAS_NUM_THREADS=1 python benchmarks/plan_tasks.py [--tasks catch-low ...] [--repeats 3] [--json]
        [--md benchmarks/results]   (the docs' tables: plan_tasks.md, switching_times.md)
        [--from-json FILE]          (render a saved run's JSON document instead of solving)

Prints one markdown table per problem and a JSON line (``--json``: stdout holds the JSON document only).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

from tqdm import tqdm

from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json
from expert.ocp import TaskOCP, build_ocp, initial_guess, solve_ipopt, to_solver_problem
from expert.plan import plan
from expert.solver import FTCDDP, SolverOptions


def _best(fn, repeats: int):
    """The result of the fastest of ``repeats`` calls after one untimed warm-up (``.solve_time_s``)."""
    fn()
    runs = [fn() for _ in range(repeats)]
    return min(runs, key=lambda r: r.solve_time_s)


def _fixed(ocp: TaskOCP, durations: list[float]) -> TaskOCP:
    """The OCP with every phase's duration fixed (``t_min = t_max``) at ``durations``."""
    phases = [
        dataclasses.replace(ph, duration=T, t_min=T, t_max=T)
        for ph, T in zip(ocp.phases, durations, strict=True)
    ]
    return dataclasses.replace(ocp, phases=phases)


def _row(task: str, ocp: TaskOCP, repeats: int, options: SolverOptions) -> dict:
    guess = initial_guess(ocp)
    ri = _best(lambda: solve_ipopt(ocp, init=guess), repeats)
    rm = _best(lambda: solve_ipopt(ocp, init=guess, expand=False), repeats)
    problem = to_solver_problem(ocp, durations=guess[2], jit=True)
    rd = _best(lambda: FTCDDP(options).solve(problem, init=guess[:2]), repeats)
    # the plan's own constraint report on FT-CDDP's trajectory (dynamics, resets, rows, bounds)
    pr = plan(task, ocp=ocp, jit=True, options=options)
    ref = ri.cost_at_feasibility
    return {
        "task": task,
        "ipopt": {
            "status": ri.status,
            "iterations": ri.iterations,
            "cost": ri.cost,
            "cost_at_feasibility": ref,
            "time_s": ri.solve_time_s,
            "durations": ri.durations,
            "mx_iterations": rm.iterations,
            "mx_time_s": rm.solve_time_s,
        },
        "ftcddp": {
            "status": rd.status.value,
            "iterations": rd.iterations,
            "cost": rd.cost,
            "time_s": rd.solve_time_s,
            "ms_per_iteration": 1e3 * rd.solve_time_s / max(rd.iterations, 1),
            "factorizations_per_iteration": rd.factorizations / max(rd.iterations, 1),
            "feasibility": max(rd.max_eq_violation, rd.max_ineq_violation),
            "stationarity": rd.stationarity,
            "plan_max_violation": max(pr.max_eq_violation, pr.max_ineq_violation),
            "durations": list(rd.durations),
        },
        "cost_rel_diff": (rd.cost - ref) / abs(ref),
        "cost_rel_diff_raw": (rd.cost - ri.cost) / abs(ri.cost),
        "time_ratio": rd.solve_time_s / ri.solve_time_s,
        "time_ratio_mx": rd.solve_time_s / rm.solve_time_s,
    }


def _fpi(d: dict) -> float:
    """Factorisations per iteration (NaN in a JSON document from before they were counted)."""
    return d.get("factorizations_per_iteration", math.nan)


def _table(title: str, rows: list[dict]) -> str:
    out = [
        f"### {title}",
        "",
        "| task | IPOPT it | IPOPT time (s) | IPOPT J (at feasibility) | FT-CDDP status | it | time (s) "
        "| ms/it | fact./it | J | rel. diff (raw) | (at feas.) | max viol | KKT | time ratio | IPOPT (MX) it "
        "| time (s) | ratio |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        i, d = r["ipopt"], r["ftcddp"]
        out.append(
            f"| {r['task']} | {i['iterations']} | {i['time_s']:.3f} | {i['cost']:.6f} "
            f"({i['cost_at_feasibility']:.6f}) | {d['status']} | {d['iterations']} | {d['time_s']:.3f} "
            f"| {d['ms_per_iteration']:.2f} | {_fpi(d):.2f} | {d['cost']:.6f} "
            f"| {r['cost_rel_diff_raw']:+.1e} "
            f"| {r['cost_rel_diff']:+.1e} "
            f"| {d['plan_max_violation']:.1e} | {d['stationarity']:.1e} | {r['time_ratio']:.2f} "
            f"| {i['mx_iterations']} | {i['mx_time_s']:.3f} | {r['time_ratio_mx']:.2f} |"
        )
    return "\n".join(out)


def _summary(rows: list[dict]) -> str:
    """The solver page's table (``--md``): iterations, times and ratios, cost against IPOPT."""
    out = [
        "| task | FT-CDDP iterations | time (s) | ms / iteration | factorisations / iteration "
        "| IPOPT iterations | time (s) SX / MX | ratio SX / MX | cost vs IPOPT (raw / at feasibility) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        i, d = r["ipopt"], r["ftcddp"]
        out.append(
            f"| {r['task']} | {d['iterations']} | {d['time_s']:.2f} | {d['ms_per_iteration']:.2f} "
            f"| {_fpi(d):.2f} | {i['iterations']} "
            f"| {i['time_s']:.2f} / {i['mx_time_s']:.2f} | {r['time_ratio']:.2f} / {r['time_ratio_mx']:.2f} "
            f"| {r['cost_rel_diff_raw']:+.1e} / {r['cost_rel_diff']:+.1e} |"
        )
    return "\n".join(out) + "\n"


def _switching_times(rows: list[dict]) -> str:
    """The model page's table (``--md``): FT-CDDP's switching times ``[t1, t2, t3, t4]`` and the paper's."""
    out = ["| task | ours (FT-CDDP) | IPOPT | paper |", "|---|---|---|---|"]
    for r in rows:
        cols = []
        for T in (r["ftcddp"]["durations"], r["ipopt"]["durations"]):
            t = [T[0], T[0], T[0] + T[1], T[0] + T[1] + T[2]]  # colliding takes no time
            cols.append(" / ".join(f"{v:.3f}" for v in t))
        paper = " / ".join(f"{v:g}" for v in get_task(r["task"]).paper_switching_times)
        out.append(f"| {r['task']} | {cols[0]} | {cols[1]} | {paper} |")
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=[t for t in TASKS if t != "grasp-exp"])
    ap.add_argument("--repeats", type=int, default=3, help="timed solves per solver and task (best of)")
    ap.add_argument("--no-fixed", action="store_true", help="skip the fixed-duration table")
    ap.add_argument("--json", action="store_true", help="stdout: one JSON document, nothing else")
    ap.add_argument("--md", metavar="DIR", help="also write plan_tasks.md and switching_times.md there")
    ap.add_argument(
        "--from-json", metavar="FILE", help="render a previous run's JSON document, solve nothing"
    )
    a = ap.parse_args()
    if a.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {a.repeats}")
    if a.md and not Path(a.md).is_dir():
        ap.error(f"--md: no such directory {a.md!r}")
    for t in a.tasks:
        get_task(t)  # an unknown name fails here, before any solve
    if a.from_json:
        doc = json.loads(Path(a.from_json).read_text())
    else:
        options = SolverOptions()
        free, fixed = [], []
        for task in tqdm(a.tasks, desc="plan_tasks", file=sys.stderr):
            ocp = build_ocp(get_task(task))
            free.append(_row(task, ocp, a.repeats, options))
            if not a.no_fixed:
                fixed.append(_row(task, _fixed(ocp, free[-1]["ipopt"]["durations"]), a.repeats, options))
        doc = {"benchmark": "plan_tasks", "repeats": a.repeats,
               "free_durations": free, "fixed_durations": fixed}
    free, fixed = doc["free_durations"], doc["fixed_durations"]
    if a.md:
        (Path(a.md) / "plan_tasks.md").write_text(_summary(free))
        (Path(a.md) / "switching_times.md").write_text(_switching_times(free))
    if a.json:
        print_json(doc)
        return
    print(_table("Free durations (the Table I OCPs)", free))
    if fixed:
        print()
        print(_table("Durations fixed at IPOPT's optimum", fixed))
    worst = max(r["time_ratio"] for r in free)
    worst_mx = max(r["time_ratio_mx"] for r in free)
    its = max(r["ftcddp"]["iterations"] for r in free)
    print(
        f"\nfree durations: all converged {all(r['ftcddp']['status'] == 'converged' for r in free)}, "
        f"max iterations {its}, worst time ratio FT-CDDP/IPOPT {worst:.2f} (SX), {worst_mx:.2f} (MX)"
    )
    print_json(doc)



if __name__ == "__main__":
    main()
