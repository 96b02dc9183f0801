"""FT-CDDP vs IPOPT on the solver's test problems at ~300 knots, both solved in this run.

Same problem object for both (IPOPT gets a multiple-shooting transcription with identical discrete
dynamics, costs, constraints, bounds, reset maps and free durations), same initial guess (the DDP's
initial rollout) and the same tolerances: feasibility 1e-6, stationarity 1e-6 (IPOPT: ``tol`` and
``constr_viol_tol``).  Times are the best of ``--repeat`` alternating solves after one warm-up solve
(casadi function construction, jit and numba compilation are excluded from both).  Also times a
warm-started re-solve after a one-knot shift (receding horizon: ``shifted(1, mode="time")`` when the
first phase is free, i.e. ends at an event, else ``mode="knots"``), for FT-CDDP and for IPOPT from the
shifted guess.

FT-CDDP's derivative kernels are casadi-jit compiled (C, -O3) by default, its rollout runs on casadi's
VM, its backward pass in numba; ``--no-jit`` puts the derivatives on the VM too.  IPOPT's NLP functions
run on casadi's VM (jit-compiling them took 21 s per problem and saved 13% on ``impact_3phase``).
Usage: ``PYTHONPATH=. python benchmarks/ddp_vs_ipopt.py [--repeat 7] [--knots 300] [--no-jit]
[--set inner_model='"active_set"' ...]`` (``--set``: extra ``SolverOptions`` as name=value, Python literals).
Prints a table and, last, one JSON line ``{"benchmark": "ddp_vs_ipopt", ...}``.
"""

from __future__ import annotations

import argparse
import ast
import json
import platform
import time

import numpy as np

from expert.solver import FTCDDP, SolverOptions, transcribe_ipopt
from expert.solver import examples as ex

TOL = 1e-6


def problems(n: int) -> dict:
    third = n // 3
    return {
        "lq": ex.lq_problem(N=n)[0],
        "pendulum": ex.pendulum_problem(N=n),
        "pendulum+bounds": ex.pendulum_problem(N=n, tau_max=4.0),
        "pendulum+state_ineq": ex.pendulum_problem(N=n, omega_max=4.0),
        "pendulum+bounds+state": ex.pendulum_problem(N=n, tau_max=4.0, omega_max=3.0),
        "pendulum+equality": ex.pendulum_problem(N=n, power_eq=True),
        "free_time_DI(T0<T*)": ex.double_integrator_free_time(N=n, T0=1.0),
        "free_time_DI(T0>T*)": ex.double_integrator_free_time(N=n, T0=4.0),
        "impact_2phase": ex.impact_problem((n // 2, n // 2)),
        "impact_3phase": ex.impact_problem((third, third, third), three_phases=True),
    }


def timed_pair(fa, fb, repeat: int):
    """Best-of-``repeat`` wall time of ``fa`` and ``fb``, run alternately (the machine is shared, so the
    minimum is the least load-dependent statistic and alternation exposes both to the same load)."""
    out_a, out_b = fa(), fb()  # warm-up (first-call costs excluded)
    ta, tb = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        out_a = fa()
        ta.append(time.perf_counter() - t)
        t = time.perf_counter()
        out_b = fb()
        tb.append(time.perf_counter() - t)
    return out_a, min(ta), out_b, min(tb)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--knots", type=int, default=300)
    ap.add_argument("--no-jit", action="store_true", help="DDP derivative kernels on casadi's VM, not jit")
    ap.add_argument("--set", nargs="*", default=[], help="extra SolverOptions as name=value")
    args = ap.parse_args()
    ex.JIT = not args.no_jit
    extra = {k: ast.literal_eval(v) for k, v in (s.split("=", 1) for s in args.set)}
    opts = SolverOptions(
        max_iterations=500, tol_cost=1e-9, tol_feasibility=TOL, tol_stationarity=TOL, **extra
    )
    solver = FTCDDP(opts)
    rows = []
    hdr = (
        f"{'problem':24s} {'knots':>5s} | {'DDP ms':>8s} {'it':>4s} {'cost':>14s} {'viol':>8s} | "
        f"{'IPOPT ms':>8s} {'it':>4s} {'cost':>14s} {'viol':>8s} | {'ratio':>6s} {'rel dJ':>8s} | "
        f"{'warm DDP ms':>11s} {'it':>3s} {'warm IPOPT ms':>13s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for name, pr in problems(args.knots).items():
        guess = solver._initial(pr, None)[0]
        tr = transcribe_ipopt(pr, tol=TOL, constr_viol_tol=TOL)
        res, t_ddp, ref, t_ip = timed_pair(
            lambda pr=pr: solver.solve(pr),
            lambda tr=tr, g=guess, pr=pr: tr.solve(g.X, g.U, pr.durations()),
            args.repeat,
        )
        # receding horizon: the state one knot later, warm start from the shifted result
        new = pr.with_x0(res.xs[0][1])
        # an event-ended (free) first phase shrinks by dt_0; a fixed horizon slides by one knot
        sh = res.shifted(1, mode="time" if pr.phases[0].free else "knots")
        tr2 = transcribe_ipopt(new, tol=TOL, constr_viol_tol=TOL)
        warm, t_warm, _, t_ipw = timed_pair(
            lambda new=new, sh=sh: solver.solve(new, init=sh),
            lambda tr2=tr2, sh=sh: tr2.solve(sh.xs, sh.us, sh.durations),
            args.repeat,
        )
        n_knots = sum(p.n_knots for p in pr.phases)
        viol = max(res.max_eq_violation, res.max_ineq_violation)
        iviol = max(ref.max_eq_violation, ref.max_ineq_violation)
        rel = abs(res.cost - ref.cost) / max(abs(ref.cost), 1e-12)
        row = dict(
            problem=name,
            knots=n_knots,
            phases=len(pr.phases),
            ddp_ms=1e3 * t_ddp,
            ddp_iterations=res.iterations,
            ddp_status=res.status.value,
            ddp_cost=res.cost,
            ddp_violation=viol,
            ipopt_ms=1e3 * t_ip,
            ipopt_iterations=ref.iterations,
            ipopt_status=ref.status,
            ipopt_cost=ref.cost,
            ipopt_violation=iviol,
            ratio=t_ip / t_ddp,
            rel_cost_diff=rel,
            warm_ddp_ms=1e3 * t_warm,
            warm_ddp_iterations=warm.iterations,
            warm_ddp_status=warm.status.value,
            warm_ipopt_ms=1e3 * t_ipw,
        )
        rows.append(row)
        flag = "" if res.converged else "!"
        print(
            f"{name:24s} {n_knots:5d} | {1e3 * t_ddp:8.1f} {res.iterations:4d}{flag} {res.cost:14.8f} "
            f"{viol:8.1e} | {1e3 * t_ip:8.1f} {ref.iterations:4d} {ref.cost:14.8f} {iviol:8.1e} | "
            f"{t_ip / t_ddp:6.2f} {rel:8.1e} | {1e3 * t_warm:11.2f} {warm.iterations:3d} {1e3 * t_ipw:13.1f}"
        )
    ratios = [r["ratio"] for r in rows]
    summary = {
        "benchmark": "ddp_vs_ipopt",
        "knots": args.knots,
        "repeat": args.repeat,
        "machine": platform.processor() or platform.machine(),
        "jit": ex.JIT,
        "options": extra,
        "min_ratio": min(ratios),
        "geomean_ratio": float(np.exp(np.mean(np.log(ratios)))),
        "all_3x_faster": all(r >= 3.0 for r in ratios),
        "max_warm_ddp_ms": max(r["warm_ddp_ms"] for r in rows),
        "all_warm_under_10ms": all(r["warm_ddp_ms"] < 10.0 for r in rows),
        "all_converged": all(r["ddp_status"] == "converged" for r in rows),
        "max_rel_cost_diff": max(r["rel_cost_diff"] for r in rows),
        "rows": rows,
    }
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
