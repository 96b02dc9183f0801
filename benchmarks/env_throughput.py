"""Env steps/s for every registered id against raw ``mujoco.mj_step`` on the same model and frame_skip.

The reference is ``mujoco.mj_step(model, data, nstep=frame_skip)`` on a copy of the env's own compiled
model, timed in the same process, so the ratio is the cost of the Gymnasium layer (action checks,
substep contact monitoring, observation, phases, reward, info). Two env figures: the bare env
(``env.unwrapped``) and the full ``gymnasium.make`` stack (env checker, order enforcing).

    python benchmarks/env_throughput.py [--steps 3000] [--repeats 3]

Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import gymnasium as gym
import mujoco
import numpy as np

import dyngrasp_env


def _rate(fn, n: int, repeats: int) -> float:
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = max(best, n / (time.perf_counter() - t0))
    return best


def bench(env_id: str, steps: int, repeats: int, seed: int = 0) -> dict:
    wrapped = gym.make(env_id)
    env = wrapped.unwrapped
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.01, 0.01, size=(steps, *env.action_space.shape)).astype(np.float32)
    actions[:, 0] -= 0.25  # drive into the object so contacts, phases and landing logic all run
    actions[:, 1] = 0.001  # and keep the palm skimming, not scraping the table

    # One pass of the env records where episodes end, so the raw loop replays the same physics:
    # same initial state, same ctrl sequence, resets at the same steps.
    env.reset(seed=seed)
    state_size = mujoco.mj_stateSize(env.model, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init_state = np.empty(state_size)
    mujoco.mj_getState(env.model, env.data, init_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrls = np.empty((steps, env.model.nu))
    resets = np.zeros(steps, dtype=bool)
    for i in range(steps):
        ctrls[i] = env._action_to_ctrl(actions[i].astype(np.float64).tolist())
        _, _, term, trunc, _ = env.step(actions[i])
        if term or trunc:
            resets[i] = True
            env.reset(seed=seed)

    def run(e):
        def go(n):
            e.reset(seed=seed)
            for i in range(n):
                _, _, term, trunc, _ = e.step(actions[i])
                if term or trunc:
                    e.reset(seed=seed)
        return go

    model = env.model
    data = mujoco.MjData(model)
    frame_skip = env.frame_skip

    def raw(n):
        mujoco.mj_setState(model, data, init_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        for i in range(n):
            data.ctrl[:] = ctrls[i]
            mujoco.mj_step(model, data, nstep=frame_skip)
            if resets[i]:
                mujoco.mj_setState(model, data, init_state, mujoco.mjtState.mjSTATE_FULLPHYSICS)

    r_raw = r_env = r_wrapped = 0.0
    for _ in range(repeats):  # interleaved, best of each: robust to other load on the machine
        r_raw = max(r_raw, _rate(raw, steps, 1))
        r_env = max(r_env, _rate(run(env), steps, 1))
        r_wrapped = max(r_wrapped, _rate(run(wrapped), steps, 1))
    wrapped.close()
    return {
        "env_id": env_id,
        "episodes": int(resets.sum()),
        "raw_steps_per_s": r_raw,
        "env_steps_per_s": r_env,
        "make_steps_per_s": r_wrapped,
        "overhead_env": r_raw / r_env,
        "overhead_make": r_raw / r_wrapped,
        "sim_seconds_per_wall_second": r_env * env.dt,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    rows = [bench(eid, args.steps, args.repeats) for eid in dyngrasp_env.ENV_IDS]
    print(f"{'env id':24s} {'raw mj_step':>12s} {'env.step':>10s} {'make stack':>11s} "
          f"{'overhead':>9s} {'(make)':>7s}")
    for r in rows:
        print(f"{r['env_id']:24s} {r['raw_steps_per_s']:12.0f} {r['env_steps_per_s']:10.0f} "
              f"{r['make_steps_per_s']:11.0f} {r['overhead_env']:8.2f}x {r['overhead_make']:6.2f}x")
    print(json.dumps({
        "benchmark": "env_throughput", "unit": "env steps/s (control steps of frame_skip substeps)",
        "mujoco": mujoco.__version__, "gymnasium": gym.__version__,
        "machine": platform.processor() or platform.machine(),
        "max_overhead_env": max(r["overhead_env"] for r in rows),
        "max_overhead_make": max(r["overhead_make"] for r in rows),
        "rows": rows,
    }))


if __name__ == "__main__":
    main()
