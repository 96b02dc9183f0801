"""The flight model's measured strike: fit it per task, check it against MuJoCo off its grid, and write it.

Per task, the strike of ``expert/configs/flight.yaml`` (palm coasting into the standing object at constant
velocity, holding it through the contact) is measured on the grid there and fitted
(:func:`expert.strike_calibration.fit_strike_map`); then ``--validate`` random strikes inside the grid's box
(seeded) are measured afresh and compared with the fit, beside the analytic plastic impact map of
:mod:`expert.model.impact` at the same strikes. ``--write`` stores the fits in ``expert/configs/strike.yaml``,
which the flight model plans with.

    python benchmarks/strike_model.py [--tasks ...] [--validate 40] [--write] [--json]

Prints a table (``--json``: one JSON document on stdout).
"""

from __future__ import annotations

import argparse
import sys

import gymnasium as gym
import numpy as np

import dyngrasp_env  # noqa: F401
from dyngrasp_env.tasks import TASKS, get_task
from expert.cli_output import print_json
from expert.model.dynamics import NQ, NX, TwoBody
from expert.model.impact import impact_map
from expert.model.strike import save_strike_maps
from expert.strike_calibration import fit_strike_map, measure_strike, palm_pose_at_contact


def _plastic_spin(body: TwoBody, speed: float, lift: float, tilt: float) -> float:
    """The analytic (plastic, sticking) impact map's post-impact spin for the same strike."""
    x = np.zeros(NX)
    x[:3] = (*palm_pose_at_contact(body, tilt, body.contact_height), tilt)
    x[3:6] = body.object_rest_q()
    x[NQ : NQ + 3] = (-speed, lift, 0.0)
    return float(impact_map(body, x)[NQ + 5])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tasks", nargs="*", default=list(TASKS), help="Table I tasks")
    p.add_argument("--validate", type=int, default=40, help="fresh off-grid strikes per task")
    p.add_argument("--seed", type=int, default=0, help="seed of the validation strikes")
    p.add_argument("--write", action="store_true", help="store the fits in expert/configs/strike.yaml")
    p.add_argument("--json", action="store_true", help="stdout: one JSON document")
    a = p.parse_args()
    for t in a.tasks:
        get_task(t)
    rows, maps = [], []
    for task in a.tasks:
        smap, X, _ = fit_strike_map(task)
        maps.append(smap)
        spec = get_task(task)
        body = TwoBody.from_task(spec, strike_height=smap.strike_height)
        env = gym.make(spec.env_id, frame_skip=1, max_episode_seconds=5.0, max_episode_steps=5000)
        lo, hi = np.array([smap.ranges[k] for k in ("speed", "lift", "tilt")]).T
        V = lo + (hi - lo) * np.random.default_rng(a.seed).uniform(size=(a.validate, 3))
        Y = np.array([measure_strike(env, body, *v, smap.strike_height, smap.coast, smap.hold) for v in V])
        env.close()
        P = np.array([smap.predict(*v) for v in V])
        plastic = np.array([_plastic_spin(body, *v) for v in V])
        rel = np.abs(P[:, 5] - Y[:, 5]) / np.abs(Y[:, 5])
        rel_plastic = np.abs(plastic - Y[:, 5]) / np.abs(Y[:, 5])
        rows.append({
            "task": task, "grid_points": len(X), "loo": smap.residuals,
            "validation_strikes": a.validate,
            "spin_rel_error_max": float(rel.max()), "spin_rel_error_p90": float(np.percentile(rel, 90)),
            "velocity_error_max": float(np.abs(P[:, 3:5] - Y[:, 3:5]).max()),
            "position_error_max_mm": float(np.abs(P[:, :2] - Y[:, :2]).max() * 1e3),
            "angle_error_max": float(np.abs(P[:, 2] - Y[:, 2]).max()),
            "plastic_map_spin_rel_error_median": float(np.median(rel_plastic)),
            "spin_range": [float(Y[:, 5].min()), float(Y[:, 5].max())],
        })
        print(f"{task}: fitted on {len(X)} strikes, checked on {a.validate}", file=sys.stderr)
    if a.write:
        save_strike_maps(maps)
    doc = {"benchmark": "strike_model", "seed": a.seed, "written": bool(a.write), "rows": rows}
    if a.json:
        print_json(doc)
        return
    print(f"{'task':11s} {'LOO spin':>9s} {'spin max':>9s} {'spin p90':>9s} {'vel max':>8s} {'pos mm':>7s} "
          f"{'plastic map':>11s}  spin range")
    for r in rows:
        print(f"{r['task']:11s} {100 * r['loo']['spin_rel']:8.1f}% {100 * r['spin_rel_error_max']:8.1f}% "
              f"{100 * r['spin_rel_error_p90']:8.1f}% {r['velocity_error_max']:8.3f} "
              f"{r['position_error_max_mm']:7.2f} {100 * r['plastic_map_spin_rel_error_median']:10.0f}%  "
              f"{r['spin_range'][0]:.1f} … {r['spin_range'][1]:.1f} rad/s")
    print(__import__("json").dumps(doc))


if __name__ == "__main__":
    main()
