"""Warm re-solves of what is left of each task's plan, from perturbed states, in two forms.

For each task: one cold FT-CDDP solve (the plan); then re-solves along it, each from the plan's state
there perturbed by the size of the env's ``default`` observation noise (0.5 mm on the palm's horizontal
position, 0.005 m/s on the velocities, in directions the phase's contacts allow: see ``_perturb``; heights
and angles are left alone because a row at the first knot that depends on the state alone cannot be
restored by any control), warm started from the plan,
with enough noise draws per point for ``--min-resolves`` re-solves:

* mode ``tail``: at every knot of the plan, ``Problem.tail`` / ``SolverResult.tail``: the elapsed knots
  dropped, the plan's grid and durations kept (a committed schedule; the plan's tail solves it exactly),
  except the rolling phase's remaining duration, which stays free (``EVENT_ENDED``: the landing);
* mode ``remaining``: at every control period (``--period``, 10 ms), ``Problem.remaining`` /
  ``SolverResult.remaining``: the durations free, each phase's knot count kept (the plan resampled);
* mode ``measured``: as ``tail``, from MuJoCo's state instead of a perturbed plan state: the palm's and
  object's poses and velocities at the knot's time in the plan's own episode, its open-loop replay
  (:func:`expert.replay.replay_states`, 1 ms steps, preset ``--randomization``, seeds from ``--seed``):
  the approach MuJoCo tracks to a fraction of a millimetre, the strike and the rolling contact as MuJoCo
  makes them; one re-solve per knot and episode.

Each re-solve runs to convergence (``SolverOptions()``) and as a real-time iteration (``max_iterations
= --rti``; the table gives the residuals it stopped at). IPOPT (``transcribe_ipopt`` of the same problem,
primal warm start from the same guess, at most 500 iterations) solves every ``--ipopt-every``-th re-solve in
the same run. Times are the solvers' own (``solve_time_s``), compiled code and numba kernels warm.

    OPENBLAS_NUM_THREADS=1 python benchmarks/plan_warm_resolve.py [--tasks ...]
        [--modes tail remaining measured] [--min-resolves 200] [--episodes 1]
        [--randomization none] [--json]
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dyngrasp_env  # noqa: F401  (registers the envs)
from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_args import randomization
from expert.cli_output import print_json
from expert.model.dynamics import NQ, X_O, X_R, Z_O
from expert.ocp import initial_guess, to_solver_problem
from expert.plan import plan
from expert.replay import replay_states
from expert.solver import FTCDDP, SolverOptions, SolverStatus, transcribe_ipopt

# the default preset's observation noise (dyngrasp_env.randomization): positions (m), velocities (m/s)
NOISE_POS, NOISE_VEL = 0.0005, 0.005
MODES = ("tail", "remaining", "measured")
# in mode tail, phases whose end is the object's event (the landing), not the schedule's: their remaining
# duration stays free (committed, 45-57 % of rolling tails converged under a shared velocity error; free,
# 80-100 %); the approach (the strike) and the catch keep the plan's schedule
EVENT_ENDED = {"roll"}
REPLAY_ENV = {"frame_skip": 1, "max_episode_steps": 1500}  # the plan's timing at 1 ms, as open_loop_replay
IPOPT_MAX_ITER = 500  # IPOPT runs to 3000 iterations (minutes) on some perturbed remaining problems


def _advance(result, t: float):
    """``(elapsed, phase)`` of time ``t`` inside ``result``'s phases, or None past the end."""
    elapsed, phase = t, 0
    while elapsed >= result.durations[phase]:
        elapsed -= result.durations[phase]
        phase += 1
        if phase == len(result.durations):
            return None
    return elapsed, phase


def _perturb(x: np.ndarray, rng: np.random.Generator, phase: int) -> np.ndarray:
    """The palm's x by ``NOISE_POS`` and velocities by ``NOISE_VEL`` (normal), consistent with the phase's
    contacts: before the strike the palm's velocities only (the object stands still, to 1 µm in the env,
    which any estimator knows); after it, one linear velocity error shared by palm and object and the
    palm's spin (the palm's edge is its frame's origin), which keep the contact's relative velocity, as
    an estimator that knows the contact would."""
    x = x.copy()
    x[X_R] += NOISE_POS * rng.standard_normal()
    e = NOISE_VEL * rng.standard_normal(3)
    x[NQ + X_R : NQ + X_R + 3] += e  # the palm's velocities (x, z, angle)
    if phase > 0:
        x[NQ + X_O : NQ + Z_O + 1] += e[:2]  # the object's linear velocity
    return x


def _replayed_states(plan_result, preset, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, X)``: MuJoCo's state after every 1 ms step of one open-loop replay of the plan
    (:func:`expert.replay.replay_states`), in the model's order (``q_r, q_o, q̇_r, q̇_o``)."""
    env = gym.make(get_task(plan_result.task).env_id, randomization=preset, **REPLAY_ENV)
    ts, X, *_ = replay_states(env, plan_result, seed)
    env.close()
    return ts, X


def _measured(problem, cold, solver: FTCDDP, points, episodes: list[tuple[np.ndarray, np.ndarray]]):
    """Per episode and point: the tail from MuJoCo's state at the knot's time (the step nearest it), warm
    from the plan's tail."""
    starts = np.concatenate([[0.0], np.cumsum(cold.durations)[:-1]])
    out = []
    for ts, X in episodes:
        for phase, where in points:
            t = starts[phase] + where * cold.durations[phase] / cold.us[phase].shape[0]
            if t > ts[-1]:
                continue
            x0 = X[int(np.argmin(np.abs(ts - t)))]
            init = _warm(problem, cold, "tail", phase, where)
            sub = _subproblem(problem, cold, "tail", phase, where, x0)
            out.append(_record(solver.solve(sub, init=init), phase))
    return out


def _points(cold, mode: str, period: float, min_left: float):
    """Where re-solves happen along the plan, until ``min_left`` s are left: ``(phase, where)`` with
    ``where`` the knot (mode ``tail``: every knot, the plan's grid) or the time into the phase (mode
    ``remaining``: every control period)."""
    total, out = float(np.sum(cold.durations)), []
    if mode in ("tail", "measured"):
        start = 0.0
        for i, T in enumerate(cold.durations):
            N = cold.us[i].shape[0]
            for k in range(1 if i == 0 else 0, N):
                if start + k * T / N <= total - min_left + 1e-12:
                    out.append((i, k))
            start += T
        return out
    t = period
    while t <= total - min_left + 1e-12:
        where = _advance(cold, t)
        if where is None:
            break
        out.append((where[1], where[0]))
        t += period
    return out


def _subproblem(problem, cold, mode: str, phase: int, where, x0):
    if mode == "tail":
        free = problem.phases[phase].name in EVENT_ENDED
        return problem.tail(phase, where, x0, cold.durations, free_current=free)
    return problem.remaining(where, x0, phase)


def _warm(problem, cold, mode: str, phase: int, where):
    if mode == "tail":
        return cold.tail(phase, where, free_current=problem.phases[phase].name in EVENT_ENDED)
    return cold.remaining(where, phase)


def _record(r, phase: int) -> dict:
    """What a re-solve's row keeps."""
    return {
        "time_s": r.solve_time_s,
        "iterations": r.iterations,
        "status": r.status.value,
        "feasibility": max(r.max_eq_violation, r.max_ineq_violation),
        "stationarity": r.stationarity,
        "phase": phase,
    }


def _resolves(problem, cold, solver: FTCDDP, mode: str, points, draws: int, rng, ipopt_every: int = 0):
    """Per point and draw: the problem left there (``mode``) from the plan's state, perturbed, solved warm
    from the plan; a row per re-solve, and IPOPT's rows."""
    out, ipopt, n = [], [], 0
    for phase, where in points:
        init = _warm(problem, cold, mode, phase, where)
        for _ in range(draws):
            sub = _subproblem(problem, cold, mode, phase, where, _perturb(init.xs[0][0], rng, phase))
            r = solver.solve(sub, init=init)
            out.append(_record(r, phase))
            if ipopt_every and n % ipopt_every == 0:
                ri = transcribe_ipopt(sub, max_iter=IPOPT_MAX_ITER).solve(init.xs, init.us, init.durations)
                ipopt.append(
                    {
                        "time_s": ri.solve_time_s,
                        "iterations": ri.iterations,
                        "success": ri.success,
                        "cost": ri.cost,
                        "ftcddp_cost": r.cost,
                        "ftcddp_converged": r.converged,
                    }
                )
            n += 1
    return out, ipopt


def _stats(rows: list[dict]) -> dict:
    t = np.array([r["time_s"] for r in rows]) * 1e3
    it = np.array([r["iterations"] for r in rows])
    conv = np.mean([r["status"] == "converged" for r in rows])
    return {
        "n": len(rows),
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        "median_iterations": float(np.median(it)),
        "max_iterations": int(it.max()),
        "converged": float(conv),
        "median_feasibility": float(np.median([r["feasibility"] for r in rows])),
        "p99_feasibility": float(np.percentile([r["feasibility"] for r in rows], 99)),
        "median_stationarity": float(np.median([r["stationarity"] for r in rows])),
        "p99_stationarity": float(np.percentile([r["stationarity"] for r in rows], 99)),
    }


def _ipopt_summary(ipopt: list[dict]) -> dict:
    it = np.array([r["time_s"] for r in ipopt]) * 1e3
    ok = [r for r in ipopt if r["success"] and r["ftcddp_converged"]]
    return {
        "n": len(ipopt),
        "median_ms": float(np.median(it)) if len(it) else None,
        "p99_ms": float(np.percentile(it, 99)) if len(it) else None,
        "success": float(np.mean([r["success"] for r in ipopt])) if ipopt else None,
        "median_iterations": float(np.median([r["iterations"] for r in ipopt])) if ipopt else None,
        "max_cost_rel_diff": max(
            (abs(r["ftcddp_cost"] - r["cost"]) / abs(r["cost"]) for r in ok), default=None
        ),
    }


def _num(v, fmt: str) -> str:
    return "–" if v is None else format(v, fmt)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="*", default=[t for t in TASKS if t != "grasp-exp"])
    ap.add_argument("--modes", nargs="*", default=list(MODES), choices=list(MODES))
    ap.add_argument("--min-resolves", type=int, default=200, help="re-solves per task and mode, at least")
    ap.add_argument("--period", type=float, default=0.01, help="control period (s), mode remaining")
    ap.add_argument("--min-left", type=float, default=0.05, help="stop when this much (s) is left")
    ap.add_argument("--rti", type=int, default=1, help="iterations per call in the RTI mode")
    ap.add_argument("--ipopt-every", type=int, default=10, help="IPOPT on every n-th re-solve")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=1, help="replayed episodes, mode measured")
    ap.add_argument("--randomization", default="none", type=randomization,
                    help="the env's randomization in mode measured: a preset name or a dict of ranges")
    ap.add_argument("--json", action="store_true", help="stdout: one JSON document, nothing else")
    a = ap.parse_args()
    checks = (("--min-resolves", a.min_resolves), ("--rti", a.rti), ("--ipopt-every", a.ipopt_every),
              ("--episodes", a.episodes))
    for name, v in checks:
        if v < 1:
            ap.error(f"{name} must be >= 1, got {v}")
    if not a.period > 0 or not a.min_left >= 0:
        ap.error(f"--period must be > 0 and --min-left >= 0, got {a.period}, {a.min_left}")
    for t in a.tasks:
        get_task(t)
    converged_solver = FTCDDP(SolverOptions())
    rti_solver = FTCDDP(SolverOptions(max_iterations=a.rti))
    doc = {"benchmark": "plan_warm_resolve", "period_s": a.period, "rti_iterations": a.rti, "rows": []}
    jobs = [(t, m) for t in a.tasks for m in a.modes]
    cold_of, pr_of = {}, {}
    for task, mode in tqdm(jobs, desc="plan_warm_resolve", file=sys.stderr):
        if task not in cold_of:  # plan(): FT-CDDP cold from the default guess, with SolverOptions()
            pr_of[task] = pr = plan(task, jit=True)
            problem = to_solver_problem(pr.ocp, durations=initial_guess(pr.ocp)[2], jit=True)
            cold_of[task] = (problem, pr.solver_result)
        problem, cold = cold_of[task]
        if cold is None or cold.status != SolverStatus.CONVERGED:
            doc["rows"].append({"task": task, "mode": mode, "cold": pr_of[task].status})
            continue
        points = _points(cold, mode, a.period, a.min_left)
        if mode == "measured":
            draws = a.episodes
            eps = [_replayed_states(pr_of[task], a.randomization, a.seed + e) for e in range(a.episodes)]
            conv, ipopt = _measured(problem, cold, converged_solver, points, eps), []
            rti = _measured(problem, cold, rti_solver, points, eps)
        else:
            draws = -(-a.min_resolves // len(points))
            rng = np.random.default_rng([a.seed, 0])
            conv, ipopt = _resolves(problem, cold, converged_solver, mode, points, draws, rng, a.ipopt_every)
            rng = np.random.default_rng([a.seed, 0])
            rti, _ = _resolves(problem, cold, rti_solver, mode, points, draws, rng)
        doc["rows"].append(
            {
                "task": task,
                "mode": mode,
                "cold_iterations": cold.iterations,
                "plan_durations": list(cold.durations),
                "points": len(points),
                "draws": draws,
                "converged_by_phase": {
                    str(i): float(np.mean([r["status"] == "converged" for r in conv if r["phase"] == i]))
                    for i in sorted({r["phase"] for r in conv})
                },
                "converged": _stats(conv),
                "rti": _stats(rti),
                "ipopt": _ipopt_summary(ipopt),
            }
        )
    if a.json:
        print_json(doc)
        return
    print("### Warm re-solves from perturbed states (FT-CDDP to convergence)\n")
    print(
        "| task | mode | re-solves | converged | by phase | median ms | p99 ms | max ms | median it | max it "
        "| IPOPT n | IPOPT median ms | IPOPT p99 ms | IPOPT success | max rel. cost diff |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for t in doc["rows"]:
        if "converged" not in t:
            print(f"| {t['task']} | {t['mode']} | cold solve {t['cold']} |" + " |" * 12)
            continue
        c, i = t["converged"], t["ipopt"]
        by = " / ".join(f"{100 * v:.0f}" for v in t["converged_by_phase"].values())
        diff = "–" if i["max_cost_rel_diff"] is None else f"{i['max_cost_rel_diff']:.1e}"
        print(
            f"| {t['task']} | {t['mode']} | {c['n']} | {100 * c['converged']:.1f} % | {by} % "
            f"| {c['median_ms']:.1f} | {c['p99_ms']:.1f} | {c['max_ms']:.1f} | {c['median_iterations']:.0f} "
            f"| {c['max_iterations']} | {i['n']} | {_num(i['median_ms'], '.0f')} "
            f"| {_num(i['p99_ms'], '.0f')} | {_num(i['success'] and 100 * i['success'], '.0f')} % | {diff} |"
        )
    print(f"\n### Real-time iterations ({a.rti} per call)\n")
    print(
        "| task | mode | re-solves | median ms | p99 ms | median feasibility | p99 feasibility | median KKT |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for t in doc["rows"]:
        if "rti" in t:
            r = t["rti"]
            print(
                f"| {t['task']} | {t['mode']} | {r['n']} | {r['median_ms']:.1f} | {r['p99_ms']:.1f} "
                f"| {r['median_feasibility']:.1e} | {r['p99_feasibility']:.1e} "
                f"| {r['median_stationarity']:.1e} |"
            )
    print_json(doc)



if __name__ == "__main__":
    main()
