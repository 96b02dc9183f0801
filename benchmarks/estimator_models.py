"""Which model predicts the palm and the object best in each phase, and how well the state estimator tracks.

Logs the expert's episodes (seeds ``--seed`` .. ``--seed + episodes − 1`` of every ``--envs`` id at
``--randomization``) with the true state (the env's ``palm_state()`` / ``object_state()``) and measures:

* **one-step (10 ms) prediction error** of each candidate model from the *true* state, RMS per entry
  (x, z, angle, then their rates) and phase (``standing``: before the strike; ``strike``: the control step
  in which it happens; then the env's ``collide``, ``roll``, ``hold``). Object: ``static``,
  ``constant-velocity``, ``ballistic`` (constant velocity plus gravity while no contact flag is set),
  ``carried`` (rigid in the palm frame) and ``pinned`` (the model's rolling phase, Eq. 5: the struck point
  on the palm's top edge, the object turning at its spin). Palm velocity: ``constant-velocity`` against the
  ``servo`` model ``v(t+Δt) = u + (k_p/k_v) e(t+Δt)``. At the strike: the object's velocity after it against
  the model's impact map (Eq. 4) from the state before it.
* **the values of** ``expert/configs/estimator.yaml``: the servo model's error RMS per phase, the RMS of the
  struck object's Δv/Δt.
* **the estimator** (``expert.estimation.StateEstimator``) run over the logged episodes: RMS error of its
  estimate and of the raw observation per phase, and the NEES (normalised estimation error squared,
  ``eᵀ P⁻¹ e``, 12 degrees of freedom) after the strike.

    python benchmarks/estimator_models.py [--episodes 30] [--seed 1000] [--randomization default]
        [--envs ...] [--json] [--no-progress]

Prints tables and a summary; with ``--json`` stdout holds one JSON document only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dyngrasp_env
from dyngrasp_env.envs.base import OBS_INDEX
from dyngrasp_env.tasks import get_task
from dyngrasp_env.vocabulary import GRAVITY, wrap_angle
from expert.estimation import STRUCK, StateEstimator
from expert.model.dynamics import TwoBody
from expert.model.impact import impact_map
from expert.policy import ExpertPolicy

PHASES = ("standing", "strike", "collide", "roll", "hold")


def _rot(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def log_episode(env: gym.Env, policy: ExpertPolicy, seed: int) -> dict[str, np.ndarray]:
    """Observations, executed commands, true states ``[p_r, v_r, p_o, v_o]`` and env phases of one episode."""
    u = env.unwrapped

    def true():
        (pr, vr), (po, vo) = u.palm_state(), u.object_state()
        return np.concatenate([pr, vr, po, vo])

    obs, info = env.reset(seed=seed)
    policy.reset(obs, info)
    rec = {"obs": [obs], "cmd": [], "true": [true()], "phase": [info["phase"]]}
    done = False
    while not done:
        a = policy.act(obs, info)
        obs, _, term, trunc, info = env.step(a)
        done = term or trunc
        rec["obs"].append(obs)
        rec["cmd"].append(np.asarray(a[:3], float) * u.action_scale)
        rec["true"].append(true())
        rec["phase"].append(info["phase"])
    return {k: np.array(v) for k, v in rec.items()}


def labels(log: dict[str, np.ndarray], impact_spin: float) -> list[str]:
    """Phase of each step k → k+1 (the estimator's strike test on the observation at k + 1)."""
    out, struck = [], False
    for k in range(len(log["cmd"])):
        o = log["obs"][k + 1]
        hit = o[OBS_INDEX["contact_palm_object"]] > 0.5 or abs(o[OBS_INDEX["object_spin"]]) > impact_spin
        if not struck:
            out.append("strike" if hit else "standing")
            struck = hit
        else:
            out.append(("collide", "collide", "roll", "hold")[log["phase"][k]])
    return out


def object_predictions(x: np.ndarray, xn: np.ndarray, o: np.ndarray, body: TwoBody,
                       dt: float) -> dict[str, np.ndarray]:
    """Each object model's prediction of ``[p_o, v_o]`` one step on from the true state ``x`` (``xn``: the
    true next state, of which only the palm's pose is used, by ``carried`` and ``pinned``)."""
    po, vo, pr, prn = x[6:9], x[9:12], x[0:3], xn[0:3]
    cv = np.r_[po + vo * dt, vo]
    free = o[OBS_INDEX["contact_palm_object"]] < 0.5 and o[OBS_INDEX["contact_object_table"]] < 0.5
    ball = cv - (np.r_[0, 0.5 * GRAVITY * dt * dt, 0, 0, GRAVITY * dt, 0] if free else 0.0)
    d = _rot(pr[2]).T @ (po[:2] - pr[:2])
    pos = prn[:2] + _rot(prn[2]) @ d
    g = prn[2] + po[2] - pr[2]
    carried = np.r_[pos, g, (pos - po[:2]) / dt, (g - po[2]) / dt]
    g = po[2] + vo[2] * dt
    c_r = prn[:2] + _rot(prn[2]) @ np.array(body.palm_contact_local)
    pos = c_r - _rot(g) @ np.array(body.object_contact_local)
    pinned = np.r_[pos, g, (pos - po[:2]) / dt, vo[2]]
    return {"static": np.r_[po, 0.0, 0.0, 0.0], "constant-velocity": cv, "ballistic": ball,
            "carried": carried, "pinned": pinned}


def measure(logs: list[tuple[str, dict]], randomization: str) -> dict:
    """Every figure of the module doc, from logged episodes ``[(env_id, log), ...]``."""
    pred = defaultdict(list)  # (phase, model) -> residuals
    servo = defaultdict(list)
    accel, impact = [], defaultdict(list)
    est_err, raw_err, nees = defaultdict(list), defaultdict(list), []
    for env_id, log in logs:
        env = gym.make(env_id, randomization=randomization)
        est = StateEstimator.for_env(env)
        dt, ratio = est.dt, est.servo_ratio
        body = TwoBody.from_task(get_task(env.unwrapped.task.name))
        env.close()
        lab = labels(log, est.settings.impact_spin)
        T, Z, U = log["true"], log["obs"], log["cmd"]
        est.reset(Z[0])
        for k, ph in enumerate(lab):
            x, xn = T[k], T[k + 1]
            for name, p in object_predictions(x, xn, Z[k], body, dt).items():
                r = xn[6:12] - p
                r[2] = wrap_angle(r[2])
                pred[ph, name].append(r)
            v_servo = U[k] + ratio * Z[k + 1][18:21]
            pred[ph, "palm constant-velocity"].append(xn[3:6] - x[3:6])
            pred[ph, "palm servo"].append(xn[3:6] - v_servo)
            servo["standing" if ph == "standing" else "moving"].append(xn[3:6] - v_servo)
            if ph not in ("standing", "strike"):
                accel.append((xn[9:12] - x[9:12]) / dt)
            if ph == "strike":
                pre = np.r_[x[0:3], x[6:9], x[3:6], x[9:12]]
                impact["zero prior"].append(xn[9:12])
                impact["impact map"].append(xn[9:12] - impact_map(body, pre)[9:12])
            est.update(Z[k + 1], U[k])
            e = est.state - xn
            e[[2, 8]] = wrap_angle(e[[2, 8]])
            r = Z[k + 1][:12] - xn
            r[[2, 8]] = wrap_angle(r[[2, 8]])
            est_err[ph].append(e)
            raw_err[ph].append(r)
            if est.phase == STRUCK and ph != "strike":
                nees.append(float(e @ np.linalg.solve(est.covariance, e)))

    def rms(v):
        return np.sqrt(np.mean(np.square(v), axis=0)).tolist()

    return {
        "prediction_rms": {f"{ph} | {m}": {"n": len(v), "rms": rms(v)}
                           for (ph, m), v in sorted(pred.items())},
        "servo_velocity_sd": {k: rms(v) for k, v in servo.items()},
        "object_accel_sd": rms(accel),
        "impact_velocity_rms": {k: rms(v) for k, v in impact.items()},
        "estimate_rms": {ph: {"n": len(est_err[ph]), "estimate": rms(est_err[ph]),
                              "observation": rms(raw_err[ph])} for ph in PHASES if est_err[ph]},
        "nees_struck": {"n": len(nees), "mean": float(np.mean(nees)), "median": float(np.median(nees)),
                        "dof": 12},
    }


def _fmt(v, digits: int = 4) -> str:
    return " ".join(f"{x:.{digits}g}" for x in v)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=list(dyngrasp_env.ENV_IDS))
    p.add_argument("--randomization", default="default")
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--seed", type=int, default=1000, help="first episode seed (tuning seeds: 1000)")
    p.add_argument("--json", action="store_true", help="stdout holds one JSON document only")
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args(argv)
    if a.episodes < 1:
        p.error(f"--episodes must be >= 1, got {a.episodes}")
    t0 = time.perf_counter()
    logs = []
    bar = tqdm(total=len(a.envs) * a.episodes, unit="ep", disable=a.no_progress, file=sys.stderr)
    for env_id in a.envs:
        env = gym.make(env_id, randomization=a.randomization)
        pol = ExpertPolicy(env)
        for s in range(a.seed, a.seed + a.episodes):
            logs.append((env_id, log_episode(env, pol, s)))
            bar.update()
        env.close()
    bar.close()
    res = measure(logs, a.randomization)
    res.update({"benchmark": "estimator_models", "envs": a.envs, "randomization": a.randomization,
                "episodes": a.episodes, "seed": a.seed, "wall_s": time.perf_counter() - t0})
    if a.json:
        print(json.dumps(res))
        return 0
    print(f"{len(a.envs)} ids x {a.episodes} expert episodes at {a.randomization!r}, seeds {a.seed}.."
          f"{a.seed + a.episodes - 1}; every triple is x, z, angle (m, m, rad; rates per s)")
    print("\none-step (10 ms) prediction error from the true state, RMS: pose | velocity")
    for key, r in res["prediction_rms"].items():
        v = r["rms"]
        pose = _fmt(v[:3]) if len(v) == 6 else "—"
        print(f"  {key:34s} n={r['n']:6d}  {pose:>28s} | {_fmt(v[-3:])}")
    print("\nat the strike, the object's velocity after it, RMS: " + "; ".join(
        f"{k} {_fmt(v)}" for k, v in res["impact_velocity_rms"].items()))
    print("\nexpert/configs/estimator.yaml's values: servo_velocity_sd " + "; ".join(
        f"{k} {_fmt(v, 2)}" for k, v in res["servo_velocity_sd"].items())
        + f"; object_accel_sd {_fmt(res['object_accel_sd'], 2)}")
    print("\nthe estimator: RMS error of its estimate / of the observation, [p_r, v_r, p_o, v_o]")
    for ph, r in res["estimate_rms"].items():
        print(f"  {ph:9s} n={r['n']:6d} estimate    {_fmt(r['estimate'], 2)}\n"
              f"  {'':18s} observation {_fmt(r['observation'], 2)}")
    n = res["nees_struck"]
    print(f"\nsummary: NEES after the strike mean {n['mean']:.2f}, median {n['median']:.2f} over {n['n']} "
          f"steps (12 dof: a consistent filter has mean 12, median 11.3); {res['wall_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
