"""How fast the strike spins the object in MuJoCo, per env id and randomisation preset, against the
palm's spin limit: the figure that bounds a matched-spin (soft) landing.

Per env id and preset, N seeded episodes (seeds 0..N-1) of the expert. The *strike spin* is the object's
true spin (not the noisy observation) at the end of the env's collide phase, ``collide_duration`` after
the first palm–object contact (``info["phase"]`` turns ROLL); the expert's rolling law acts during
those 20 ms, as it does in every episode. A landing with a relative spin under the env's
``soft_landing_tol`` needs the palm to spin within that of the object, so an episode whose strike spin
exceeds the palm's spin limit (the env's ``max_palm_spin``, 20 rad/s, and the expert's own ``max_spin``)
by more than the tolerance cannot land softly while the object keeps its spin (a free flight does).
Reported next to the model's post-impact spin (the IPOPT plan the expert uses) and Table I's, with the
expert's successes in the same episodes.

    python benchmarks/strike_spin.py [--episodes 100] [--envs ...] [--presets none default hard]

Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import dyngrasp_env
from dyngrasp_env.envs.base import ROLL
from expert.policy import ExpertPolicy


def strike_spins(env_id: str, preset: str, episodes: int, progress: bool = True) -> dict:
    """Strike spin (rad/s, signed) and success of ``episodes`` seeded expert episodes."""
    env = gym.make(env_id, randomization=preset)
    u = env.unwrapped
    try:
        pol = ExpertPolicy(env)
    except RuntimeError as e:  # no plan (an infeasible task)
        env.close()
        return {"env_id": env_id, "randomization": preset, "error": str(e)}
    spins, success = [], []
    for seed in tqdm(range(episodes), desc=f"{env_id} {preset}", disable=not progress, leave=False):
        obs, info = env.reset(seed=seed)
        pol.reset(obs, info)
        spin = float("nan")
        done = False
        while not done:
            obs, _, term, trunc, info = env.step(pol.act(obs, info))
            done = term or trunc
            if np.isnan(spin) and info["phase"] >= ROLL:
                spin = float(u.object_state()[1][2])
        spins.append(spin)
        success.append(bool(info["is_success"]))
    env.close()
    s = np.array(spins)
    a = np.abs(s[np.isfinite(s)])
    lim_env, lim_expert, tol = float(u.action_scale[2]), float(pol.max_spin), float(u.soft_landing_tol)
    ok = np.array(success)
    fast = np.abs(s) > lim_env + tol
    res = pol.result
    return {
        "env_id": env_id,
        "randomization": preset,
        "episodes": episodes,
        "struck": int(a.size),
        "spin_abs_median": float(np.median(a)) if a.size else None,
        "spin_abs_p10": float(np.percentile(a, 10)) if a.size else None,
        "spin_abs_p90": float(np.percentile(a, 90)) if a.size else None,
        "palm_spin_limit_env": lim_env,
        "palm_spin_limit_expert": lim_expert,
        "soft_landing_tol": tol,
        "above_env_limit": int(fast.sum()),
        "above_expert_limit": int((np.abs(s) > lim_expert + tol).sum()),
        "plan_post_impact_spin": res.extras.get("post_impact_object_spin"),
        "table_post_impact_spin": float(u.task.boundary[1].velocity[3]),
        "successes": int(ok.sum()),
        "successes_above_env_limit": int((ok & fast).sum()),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--envs", nargs="*", default=list(dyngrasp_env.ENV_IDS))
    p.add_argument("--presets", nargs="*", default=["none", "default", "hard"])
    p.add_argument("--no-progress", action="store_true")
    a = p.parse_args()
    rows = [strike_spins(e, r, a.episodes, not a.no_progress) for e in a.envs for r in a.presets]
    print(f"\n{'env id':24s} {'preset':8s} {'|ω| median':>10s} {'p10–p90':>13s} {'plan':>6s} {'Table I':>7s} "
          f"{'> 20+tol':>8s} {'> expert+tol':>12s} {'success':>8s}")
    for r in rows:
        if "error" in r:
            print(f"{r['env_id']:24s} {r['randomization']:8s} —  {r['error'][:70]}")
            continue
        n = r["episodes"]
        plan = abs(r["plan_post_impact_spin"]) if r["plan_post_impact_spin"] is not None else float("nan")
        print(f"{r['env_id']:24s} {r['randomization']:8s} {r['spin_abs_median']:10.2f} "
              f"{r['spin_abs_p10']:6.2f}–{r['spin_abs_p90']:6.2f} {plan:6.2f} "
              f"{abs(r['table_post_impact_spin']):7.2f} {r['above_env_limit']:>4d}/{n:<3d} "
              f"{r['above_expert_limit']:>8d}/{n:<3d} {r['successes']:>4d}/{n:<3d}")
    print(json.dumps({"benchmark": "strike_spin", "episodes": a.episodes, "rows": rows}))


if __name__ == "__main__":
    main()
