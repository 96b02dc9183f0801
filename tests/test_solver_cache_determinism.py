"""FT-CDDP's result does not depend on whether numba compiled its kernels in this process or loaded them
from its on-disk cache (a fastmath build rounded differently in the two cases: README, per-iteration
kernels)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

_SOLVE = """
import json
from expert.solver import FTCDDP, SolverOptions
from expert.solver import examples as ex
opts = SolverOptions(max_iterations=500, tol_cost=1e-9, tol_feasibility=1e-6, tol_stationarity=1e-6)
out = {}
for name, pr in (("state_ineq", ex.pendulum_problem(N=120, omega_max=4.0)),
                 ("impact", ex.impact_problem((40, 40, 40), three_phases=True))):
    r = FTCDDP(opts).solve(pr)
    out[name] = [r.status, len(r.history), r.cost.hex(), [float(v).hex() for v in r.xs[-1][-1]]]
from expert.plan import plan
r = plan("grasp-low", solver="ftcddp", max_iterations=40)  # a Table I OCP: 12 states, 4 phases
out["grasp-low"] = [r.status, r.iterations, float(r.cost).hex()]
print(json.dumps(out))
"""


def _run(cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), OMP_NUM_THREADS="1")
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = str(root) + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-c", _SOLVE], capture_output=True, text=True, env=env, cwd=root,
                       timeout=600, check=True)
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_cold_and_cached_kernels_give_bit_identical_solves(tmp_path: Path) -> None:
    cold = _run(tmp_path)  # compiles every kernel into the empty cache
    assert any(tmp_path.rglob("*.nbi")), "numba wrote no cache"
    warm = _run(tmp_path)  # loads them
    assert cold == warm
    assert cold["state_ineq"][0] == cold["impact"][0] == "converged"
