"""Env overhead over raw ``mujoco.mj_step`` in CPU instructions (valgrind's callgrind): load-independent.

Wall-clock steps/s (``env_throughput.py``) move with whatever else runs on a shared machine; executed
instructions do not. This script runs itself under ``valgrind --tool=callgrind`` three times — setup
only, setup + raw ``mj_step(nstep=frame_skip)`` replaying the env's physics (same initial state, ctrl
sequence and resets), setup + ``env.step`` — and reports ``(env − setup) / (raw − setup)``.

    python benchmarks/env_instructions.py [--env dyngrasp/CatchLow-v0] [--steps 3000]

Needs ``valgrind`` (Debian package). Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile


def _workload(mode: str, env_id: str, steps: int, resets_file: str) -> None:
    import gymnasium as gym
    import mujoco
    import numpy as np

    import dyngrasp_env  # noqa: F401

    env = gym.make(env_id).unwrapped
    rng = np.random.default_rng(0)
    acts = rng.uniform(-0.01, 0.01, size=(steps, *env.action_space.shape)).astype(np.float32)
    acts[:, 0] -= 0.25
    acts[:, 1] = 0.001
    env.reset(seed=0)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(env.model, kind))
    mujoco.mj_getState(env.model, env.data, state, kind)
    ctrls = [env._action_to_ctrl(a.astype(np.float64).tolist()).copy() for a in acts]
    if mode == "record":
        resets = []
        for a in acts:
            _, _, te, tr, _ = env.step(a)
            resets.append(bool(te or tr))
            if te or tr:
                env.reset()
        with open(resets_file, "w") as f:
            json.dump(resets, f)
        return
    with open(resets_file) as f:
        resets = json.load(f)
    if mode == "raw":
        m, d = env.model, mujoco.MjData(env.model)
        mujoco.mj_setState(m, d, state, kind)
        for i in range(steps):
            d.ctrl[:] = ctrls[i]
            mujoco.mj_step(m, d, nstep=env.frame_skip)
            if resets[i]:
                mujoco.mj_setState(m, d, state, kind)
    elif mode == "env":
        env.reset(seed=0)
        for i in range(steps):
            env.step(acts[i])
            if resets[i]:
                env.reset()


def _instructions(mode: str, args: argparse.Namespace, resets_file: str) -> int:
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable, __file__,
           "--worker", mode, "--env", args.env, "--steps", str(args.steps), "--resets", resets_file]
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "PYTHONHASHSEED": "0"},
                         check=True)
    return int(re.search(r"Collected : (\d+)", out.stderr).group(1))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    p.add_argument("--resets", default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker:
        if a.worker != "none":
            _workload(a.worker, a.env, a.steps, a.resets)
        else:
            _workload("setup", a.env, a.steps, a.resets)
        return
    with tempfile.TemporaryDirectory() as tmp:
        resets_file = os.path.join(tmp, "resets.json")
        _workload("record", a.env, a.steps, resets_file)
        base, raw, env = (_instructions(m, a, resets_file) for m in ("none", "raw", "env"))
    r_raw, r_env = raw - base, env - base
    print(f"{'env id':24s} {'steps':>6s} {'raw Minstr':>11s} {'env Minstr':>11s} {'overhead':>9s}")
    print(f"{a.env:24s} {a.steps:6d} {r_raw / 1e6:11.1f} {r_env / 1e6:11.1f} {r_env / r_raw:8.3f}x")
    print(json.dumps({"benchmark": "env_instructions", "env_id": a.env, "steps": a.steps,
                      "raw_instructions": r_raw, "env_instructions": r_env, "overhead": r_env / r_raw}))


if __name__ == "__main__":
    main()
