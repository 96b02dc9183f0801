"""FT-CDDP per-iteration cost on the ``ddp_vs_ipopt`` problems (300 knots): wall-time A/B, instructions.

One "round" solves the 10 benchmark problems cold and their warm re-solves after a one-knot shift (268
iterations on main).  Two modes:

* ``--ab TREE_A TREE_B [--rounds 14]``: two worker processes, one per source tree (e.g. a ``git archive``
  checkout of main and this tree), solve rounds alternately; prints the best-of-rounds time per iteration
  of every row for both and their quotient.  Alternation exposes both trees to the same machine load.
* ``--instructions``: one round inside a callgrind client-request region (setup, jit and numba compilation
  excluded), load-independent; run it as ``PYTHONPATH=TREE NUMBA_CPU_NAME=haswell NUMBA_CACHE_DIR=DIR
  valgrind --tool=callgrind --instr-atstart=no python benchmarks/solver_per_iteration.py --instructions``
  and read ``totals:`` of the dump (valgrind has no AVX-512: numba and casadi jit are built for haswell
  here; needs ``gcc`` and ``valgrind/callgrind.h``).
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_CG = """#include <valgrind/callgrind.h>
void cg_start(void) { CALLGRIND_ZERO_STATS; CALLGRIND_START_INSTRUMENTATION; }
void cg_stop(void) { CALLGRIND_STOP_INSTRUMENTATION; CALLGRIND_DUMP_STATS_AT("solves"); }
"""


def _cases(haswell: bool = False) -> tuple[object, list]:
    """The solver and, per benchmark row, ``(name, problem, shifted problem, warm start, it, warm it)``."""
    from expert.solver import FTCDDP, SolverOptions, casadi_model
    from expert.solver import examples as ex

    ex.JIT = True
    if haswell:
        casadi_model.JIT_OPTIONS["jit_options"] = {"flags": ["-O3", "-march=haswell"]}
        if hasattr(casadi_model, "ROLLOUT_JIT_OPTIONS"):
            casadi_model.ROLLOUT_JIT_OPTIONS["jit_options"] = {
                "flags": ["-O3", "-march=haswell", "-ffp-contract=off"]
            }
    path = Path(os.environ.get("PYTHONPATH", ".").split(os.pathsep)[0]) / "benchmarks" / "ddp_vs_ipopt.py"
    spec = importlib.util.spec_from_file_location("ddp_vs_ipopt", path)
    bm = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bm)
    opts = SolverOptions(max_iterations=500, tol_cost=1e-9, tol_feasibility=1e-6, tol_stationarity=1e-6)
    solver = FTCDDP(opts)
    cases = []
    for name, pr in bm.problems(300).items():
        res = solver.solve(pr)
        new = pr.with_x0(res.xs[0][1])
        sh = res.shifted(1, mode="time" if pr.phases[0].free else "knots")
        warm = solver.solve(new, init=sh)
        solver.solve(pr)
        solver.solve(new, init=sh)
        cases.append((name, pr, new, sh, res.iterations, warm.iterations))
    return solver, cases


def _worker() -> None:
    """Solve one round per line read on stdin; print the times as JSON (first line: the iterations)."""
    solver, cases = _cases()
    print(json.dumps({c[0]: [c[4], c[5]] for c in cases}), flush=True)
    for _ in sys.stdin:
        out = {}
        for name, pr, new, sh, _, _ in cases:
            t = time.perf_counter()
            solver.solve(pr)
            a = time.perf_counter() - t
            t = time.perf_counter()
            solver.solve(new, init=sh)
            out[name] = [a, time.perf_counter() - t]
        print(json.dumps(out), flush=True)


def _ab(tree_a: str, tree_b: str, rounds: int) -> None:
    def start(tree: str):
        env = dict(os.environ, PYTHONPATH=tree, OMP_NUM_THREADS="1")
        p = subprocess.Popen(
            [sys.executable, os.path.abspath(__file__), "--worker"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env=env,
        )
        return p, json.loads(p.stdout.readline())

    (pa, ita), (pb, itb) = start(tree_a), start(tree_b)
    if ita != itb:
        print(f"iterations differ: A {ita}, B {itb}")
    best: dict[str, dict[str, list[float]]] = {"a": {}, "b": {}}
    for r in range(rounds):
        order = (("a", pa), ("b", pb)) if r % 2 == 0 else (("b", pb), ("a", pa))
        for tag, p in order:
            p.stdin.write("go\n")
            p.stdin.flush()
            for k, v in json.loads(p.stdout.readline()).items():
                o = best[tag].get(k, [float("inf")] * 2)
                best[tag][k] = [min(o[0], v[0]), min(o[1], v[1])]
    for p in (pa, pb):
        p.stdin.close()
        p.wait()
    hdr = f"{'problem':24s} {'it':>3s} {'A ms/it':>8s} {'B ms/it':>8s} {'A/B':>5s}"
    print(hdr + " | warm it  A ms   B ms   A/B")
    ta = tb = 0.0
    its = 0
    for k, (i1, i2) in ita.items():
        a, b = best["a"][k], best["b"][k]
        ta, tb, its = ta + sum(a), tb + sum(b), its + i1 + i2
        print(
            f"{k:24s} {i1:3d} {1e3 * a[0] / i1:8.3f} {1e3 * b[0] / i1:8.3f} {a[0] / b[0]:5.2f} | "
            f"{i2:7d} {1e3 * a[1]:6.2f} {1e3 * b[1]:6.2f} {a[1] / b[1]:5.2f}"
        )
    print(
        f"all solves: {its} iterations, A {1e3 * ta / its:.3f} ms/it, B {1e3 * tb / its:.3f} ms/it, "
        f"A/B {ta / tb:.2f}"
    )
    print(json.dumps({
        "benchmark": "solver_per_iteration", "tree_a": tree_a, "tree_b": tree_b, "rounds": rounds,
        "iterations": its, "a_ms_per_it": 1e3 * ta / its, "b_ms_per_it": 1e3 * tb / its, "a_over_b": ta / tb,
        "rows": {k: {"iterations": ita[k], "a_s": best["a"][k], "b_s": best["b"][k]} for k in ita},
    }))


def _instructions() -> None:
    with tempfile.TemporaryDirectory() as d:
        src, lib = Path(d) / "cg.c", Path(d) / "libcg.so"
        src.write_text(_CG)
        subprocess.run(["gcc", "-O2", "-shared", "-fPIC", "-o", str(lib), str(src)], check=True)
        cg = ctypes.CDLL(str(lib))
        solver, cases = _cases(haswell=True)
        cg.cg_start()
        for _, pr, new, sh, _, _ in cases:
            solver.solve(pr)
            solver.solve(new, init=sh)
        cg.cg_stop()
    print("iterations", sum(c[4] + c[5] for c in cases))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ab", nargs=2, metavar=("TREE_A", "TREE_B"))
    ap.add_argument("--rounds", type=int, default=14)
    ap.add_argument("--instructions", action="store_true")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker()
    elif args.instructions:
        _instructions()
    elif args.ab:
        _ab(*args.ab, args.rounds)
    else:
        ap.error("--ab TREE_A TREE_B or --instructions")


if __name__ == "__main__":
    main()
