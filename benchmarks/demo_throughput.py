"""Demonstration throughput: episodes/s written to a Minari dataset with 1 and 2 worker processes.

    python benchmarks/demo_throughput.py [--env dyngrasp/CatchLow-v0] [--episodes 40] [--policy expert]

Datasets go to a temporary ``MINARI_DATASETS_PATH`` and are removed. The expert's plan (≈ 2 s of IPOPT,
once per process) is solved before timing, so both figures are episode throughput (workers are forked
and inherit it). Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile

from expert.demos import generate_demos


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--policy", default="expert")
    p.add_argument("--randomization", default="default")
    a = p.parse_args()
    import gymnasium as gym

    from expert.policies import make_policy

    make_policy(a.policy, gym.make(a.env))  # warm the per-process plan cache (excluded from the timing)
    rows = []
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        for workers in (1, 2):
            rep = generate_demos(a.env, a.episodes, f"bench/demos-w{workers}-v0", workers=workers,
                                 policy=a.policy, randomization=a.randomization, progress=False,
                                 code_permalink="benchmark")
            rows.append(rep.to_dict())
    base = rows[0]["episodes_per_s"]
    print(f"{'workers':>7s} {'episodes/s':>11s} {'speed-up':>9s} {'transitions':>12s} {'successes':>10s}")
    for r in rows:
        print(f"{r['workers']:7d} {r['episodes_per_s']:11.2f} {r['episodes_per_s'] / base:8.2f}x "
              f"{r['transitions']:12d} {r['successes']:>10d}")
    print(json.dumps({"benchmark": "demo_throughput", "env_id": a.env, "policy": a.policy, "rows": rows}))


if __name__ == "__main__":
    main()
