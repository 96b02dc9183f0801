"""The first FT-CDDP solve in a fresh process against a repeat solve in the same process, every feasible task.

Each task runs in its own fresh Python process (caches on disk warm: the compiled OCP and numba's kernels
are built by an untimed process first). In it ``expert.plan.plan(task)`` is called twice; the table gives
both solves' own time (``solve_time_s``), their ratio, and the wall time of the first ``plan()`` call and
of the imports (numba's one-time load happens when the solver is built, outside the solve).

    OPENBLAS_NUM_THREADS=1 python benchmarks/first_solve.py [--tasks ...] [--runs 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
from tqdm import tqdm

from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json

CHILD = """
import json, sys, time
t0 = time.perf_counter()
from expert.plan import plan
t1 = time.perf_counter()
a = plan(sys.argv[1], jit="auto")
t2 = time.perf_counter()
b = plan(sys.argv[1], jit="auto")
print(json.dumps({"import_s": t1 - t0, "first_plan_s": t2 - t1, "first_solve_s": a.solve_time_s,
                  "repeat_solve_s": b.solve_time_s, "iterations": a.iterations, "status": a.status}))
"""


def _child(task: str) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, task], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=[t for t in TASKS if t != "grasp-exp"])
    ap.add_argument("--runs", type=int, default=3, help="fresh processes a task (the median is reported)")
    ap.add_argument("--json", action="store_true", help="stdout: one JSON document, nothing else")
    a = ap.parse_args()
    if a.runs < 1:
        ap.error(f"--runs must be >= 1, got {a.runs}")
    for t in a.tasks:
        get_task(t)
    _child(a.tasks[0])  # untimed: the disk caches are built
    rows = []
    for task in tqdm(a.tasks, desc="first_solve", file=sys.stderr):
        runs = [_child(task) for _ in range(a.runs)]
        ratio = [r["first_solve_s"] / r["repeat_solve_s"] for r in runs]
        rows.append(
            {
                "task": task,
                "runs": runs,
                "median_ratio": float(np.median(ratio)),
                "median_first_solve_s": float(np.median([r["first_solve_s"] for r in runs])),
                "median_repeat_solve_s": float(np.median([r["repeat_solve_s"] for r in runs])),
                "median_first_plan_s": float(np.median([r["first_plan_s"] for r in runs])),
                "median_import_s": float(np.median([r["import_s"] for r in runs])),
            }
        )
    doc = {"benchmark": "first_solve", "runs": a.runs, "rows": rows,
           "max_median_ratio": max(r["median_ratio"] for r in rows)}
    if a.json:
        print_json(doc)
        return
    print("| task | first solve (s) | repeat solve (s) | ratio | first plan() (s) | imports (s) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['task']} | {r['median_first_solve_s']:.3f} | {r['median_repeat_solve_s']:.3f} "
            f"| {r['median_ratio']:.2f} | {r['median_first_plan_s']:.2f} | {r['median_import_s']:.2f} |"
        )
    print(f"\nlargest median ratio first / repeat: {doc['max_median_ratio']:.2f}")
    print_json(doc)


if __name__ == "__main__":
    main()
