"""The first check of any plan: replay it open loop in MuJoCo and measure it against itself, phase by phase.

Per task and contact model (``pinned``: the paper's rolling about the palm's edge, FT-CDDP; ``flight``: the
measured strike, a free flight and a landing guard, IPOPT with its funnel continuation), the nominal plan is
driven through the env's action interface at 1 ms steps (:class:`expert.replay.PlanReplay`: the servo
reference onto the planned pose, no feedback) and reported against the plan at randomisation ``none``:
impact time, the object's spin and centroid velocity after the strike, the planned contact window's
contact fraction and pin residual, the flight's prediction error, landing time and relative spin, final
poses and the env's outcome. Then the same command sequence on ``--episodes`` held-out seeds (from
``--seed``, default 2000) at ``default`` and ``hard``, beside the shipped tuned-law expert
(:class:`expert.policy.ExpertPolicy`, its own 10 ms control) on the same seeds: successes with Wilson 95 %
intervals and failure counts.

    OPENBLAS_NUM_THREADS=1 python benchmarks/open_loop_replay.py [--tasks ...] [--models pinned flight]
        [--episodes 100] [--seed 2000] [--presets default hard] [--json]

Prints a table (``--json``: one JSON document on stdout, ``{"benchmark", "rows", ...}``); progress on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import gymnasium as gym

import dyngrasp_env  # noqa: F401
from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json
from expert.plan import plan
from expert.policy import ExpertPolicy
from expert.replay import PlanReplay, replay_episode
from expert.rollout import evaluate

REPLAY_ENV = {"frame_skip": 1, "max_episode_steps": 1500}
"""1 ms control steps for the replay: the plan's timing resolved at the physics step."""
SOLVER = {"pinned": "ftcddp", "flight": "ipopt"}


def _plan(task: str, model: str):
    return plan(task, solver=SOLVER[model], contact_model=model)


def _row(task: str, preset: str, policy: str, summary) -> dict:
    return {"task": task, "randomization": preset, "policy": policy, "episodes": summary.episodes,
            "successes": summary.successes, "success_ci": list(summary.success_ci95),
            "failures": summary.failures,
            "landing_spin_median": summary.landing_spin_median}


def _ms(t: float | None) -> float | None:
    return None if t is None else 1e3 * t


def _f(v, fmt: str) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def markdown(doc: dict) -> str:
    """The docs' tables: the nominal replay phase by phase, Table I's spins, the held-out success rates."""
    out = ["| task | model | outcome | impact ms plan / sim | spin after the strike plan / sim "
           "| flight error mm | landing (φ < 0.05) ms plan / sim | landing relative spin |",
           "|---|---|---|---|---|---|---|---|"]
    for n in doc["nominal"]:
        if n["plan_status"] != "converged":
            out.append(f"| {n['task']} | {n['model']} | no plan ({n['plan_status']}) | | | | | |")
            continue
        outcome = "success" if n["success"] else n["failure"]
        impact = f"{_f(_ms(n['impact_time_plan']), '.1f')} / {_f(_ms(n['impact_time_sim']), '.1f')}"
        spin = f"{_f(n['spin_plan'], '.2f')} / {_f(n['spin_sim'], '.2f')}"
        landing = f"{_f(_ms(n['landing_detect_time_plan']), '.0f')} / {_f(_ms(n['landing_time_sim']), '.0f')}"
        flight, spin_l = _f(n["flight_error_max_mm"], ".1f"), _f(n["landing_spin_sim"], ".2f")
        cells = [n["task"], n["model"], outcome, impact, spin, flight, landing, spin_l]
        out.append("| " + " | ".join(cells) + " |")
    out += ["", "The object's spin (rad/s) after the strike and at the landing: Table I's, the plan's and "
            "MuJoCo's in the nominal replay (plan / MuJoCo):", "",
            "| task | Table I, after the strike | pinned | flight | Table I, at landing | pinned | flight |",
            "|---|---|---|---|---|---|---|"]
    for task in dict.fromkeys(n["task"] for n in doc["nominal"]):
        cells = {n["model"]: n for n in doc["nominal"] if n["task"] == task}
        strike, land = [], []
        for c in (cells.get("pinned", {}), cells.get("flight", {})):
            ok = c.get("plan_status") == "converged"
            pair = f"{_f(c.get('spin_plan'), '.1f')} / {_f(c.get('spin_sim'), '.1f')}"
            pair_l = (f"{_f(c.get('landing_object_spin_plan'), '.1f')} / "
                      f"{_f(c.get('landing_object_spin_sim'), '.1f')}")
            strike.append(pair if ok else "no plan")
            land.append(pair_l if ok else "no plan")
        bc = get_task(task).resolved_boundary()
        row = [task, f"{bc[1][1][3]:.1f}", *strike, f"{bc[2][1][3]:.1f}", *land]
        out.append("| " + " | ".join(row) + " |")
    held = [r for r in doc["rows"] if r["randomization"] != "none"]
    if held:
        last = doc["seed"] + doc["episodes"] - 1
        out += ["", f"Held-out seeds {doc['seed']}..{last}, successes (Wilson 95 %):", "",
                "| task | preset | policy | successes | failures |", "|---|---|---|---|---|"]
        for r in held:
            lo, hi = r["success_ci"]
            fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items() if v)
            out.append(f"| {r['task']} | {r['randomization']} | {r['policy']} "
                       f"| {r['successes']}/{r['episodes']} [{100 * lo:.0f}, {100 * hi:.0f}] % | {fails} |")
    return "\n".join(out) + "\n"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=list(TASKS), help="Table I tasks to replay")
    p.add_argument("--models", nargs="*", default=["pinned", "flight"], choices=list(SOLVER),
                   help="contact models whose plans are replayed")
    p.add_argument("--episodes", type=int, default=100, help="held-out episodes per randomised preset")
    p.add_argument("--seed", type=int, default=2000, help="first held-out seed")
    p.add_argument("--presets", nargs="*", default=["default", "hard"], help="randomised presets")
    p.add_argument("--no-baseline", action="store_true", help="skip the tuned-law expert on the same seeds")
    p.add_argument("--json", action="store_true", help="stdout: one JSON document")
    p.add_argument("--md", type=Path, default=None, metavar="DIR", help="also write DIR/open_loop_replay.md")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    a = p.parse_args()
    for t in a.tasks:
        get_task(t)  # an unknown name fails before any work
    if a.episodes < 0:
        p.error(f"--episodes must be >= 0, got {a.episodes}")
    rows, nominal = [], []
    for task in a.tasks:
        env_id = get_task(task).env_id
        for model in a.models:
            try:
                res = _plan(task, model)
            except ValueError as e:  # a model the task cannot be posed in (grasp-exp's strike map)
                print(f"{task} {model}: no plan ({e})", file=sys.stderr)
                nominal.append({"task": task, "model": model, "plan_status": "refused",
                                "violated_constraint": str(e)})
                continue
            print(f"{task} {model}: plan {res.status} ({res.solver}, {res.iterations} iterations)",
                  file=sys.stderr)
            if res.status != "converged":
                nominal.append({"task": task, "model": model, "plan_status": res.status,
                                "violated_constraint": res.violated_constraint})
                continue
            env = gym.make(env_id, **REPLAY_ENV)
            rep = replay_episode(env, res, seed=0, randomization="none")
            env.close()
            nominal.append({"model": model, "plan_status": res.status, **rep.to_dict()})
            rows.append({"task": task, "randomization": "none", "policy": f"plan-replay/{model}",
                         "episodes": 1, "successes": int(rep.success),
                         "failures": {rep.failure: 1} if not rep.success else {}})
            for preset in a.presets if a.episodes else ():
                summary, _ = evaluate(env_id, lambda env, res=res: PlanReplay(env, res), a.episodes,
                                      seed=a.seed, randomization=preset, env_kwargs=REPLAY_ENV,
                                      policy_name=f"plan-replay/{model}", progress=not a.no_progress)
                rows.append(_row(task, preset, f"plan-replay/{model}", summary))
        if not a.no_baseline and a.episodes:
            for preset in a.presets:
                summary, _ = evaluate(env_id, ExpertPolicy, a.episodes, seed=a.seed, randomization=preset,
                                      policy_name="tuned-law", progress=not a.no_progress)
                rows.append(_row(task, preset, "tuned-law", summary))
    doc = {"benchmark": "open_loop_replay", "seed": a.seed, "episodes": a.episodes, "nominal": nominal,
           "rows": rows}
    if a.md is not None:
        a.md.mkdir(parents=True, exist_ok=True)
        (a.md / "open_loop_replay.md").write_text(markdown(doc))
    if a.json:
        print_json(doc)
        return
    print(f"{'task':11s} {'model':7s} {'outcome':15s} {'impact ms':>13s} {'spin plan/sim':>15s} "
          f"{'flight mm':>9s} {'contact':>7s} {'land spin':>9s}")
    for n in nominal:
        if n["plan_status"] != "converged":
            print(f"{n['task']:11s} {n['model']:7s} no plan ({n['plan_status']})")
            continue
        fe = n["flight_error_max_mm"]
        ls = n["landing_spin_sim"]
        print(f"{n['task']:11s} {n['model']:7s} {('success' if n['success'] else n['failure']):15s} "
              f"{1e3 * n['impact_time_plan']:6.1f}/{1e3 * (n['impact_time_sim'] or math.nan):6.1f} "
              f"{n['spin_plan']:7.2f}/{(n['spin_sim'] or math.nan):7.2f} "
              f"{(fe if fe is not None else math.nan):9.2f} {(n['contact_fraction'] or math.nan):7.2f} "
              f"{(ls if ls is not None else math.nan):9.2f}")
    print()
    print(f"{'task':11s} {'preset':8s} {'policy':20s} {'success':>14s}  failures")
    for r in rows:
        if r["randomization"] == "none":
            continue
        lo, hi = r["success_ci"]
        print(f"{r['task']:11s} {r['randomization']:8s} {r['policy']:20s} "
              f"{r['successes']:4d}/{r['episodes']:<4d}"
              f"[{100 * lo:3.0f},{100 * hi:3.0f}]%  {json.dumps(r['failures'])}")
    print(json.dumps(doc, default=str))


if __name__ == "__main__":
    main()
