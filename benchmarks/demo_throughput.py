"""Demonstration throughput: episodes/s written to a Minari dataset by 1 and 2 local worker processes and by
a Ray started for the run with 1 and 2 CPUs, in one run; and whether the four datasets are identical.

    python benchmarks/demo_throughput.py [--env dyngrasp/CatchLow-v0] [--episodes 600] [--policy expert]

Datasets go to a temporary ``MINARI_DATASETS_PATH`` and are removed. The expert's plan (≈ 2 s of IPOPT,
once per process) is solved before timing, so the local rows are episode throughput (local workers are
forked and inherit it); Ray's workers are fresh processes that import the project and plan for
themselves, as on a cluster, and Ray itself starts for each Ray row: that is Ray's overhead, shown as
``start-up`` (``ray.init``) and in the whole-run figure. ``after start-up`` leaves ``ray.init`` out.
Ratios are against the local row with the same number of workers, measured in the same run.
Prints a table and one JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile

import gymnasium as gym

from dyngrasp_eval.parallel import Backend
from expert.demos import episode_differences, generate_demos, load_demos
from expert.policies import make_policy

ROWS = (("local", 1), ("local", 2), ("ray", 1), ("ray", 2))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="dyngrasp/CatchLow-v0")
    p.add_argument("--episodes", type=int, default=600)
    p.add_argument("--policy", default="expert")
    p.add_argument("--randomization", default="default")
    a = p.parse_args()
    make_policy(a.policy, gym.make(a.env))  # warm the per-process plan cache (excluded from the timing)
    rows = []
    with tempfile.TemporaryDirectory() as root:
        os.environ["MINARI_DATASETS_PATH"] = root
        for name, workers in ROWS:
            rep = generate_demos(a.env, a.episodes, f"bench/demos-{name}{workers}-v0", policy=a.policy,
                                 randomization=a.randomization, progress=False, code_permalink="benchmark",
                                 backend=Backend(name, workers))
            row = rep.to_dict()
            row["episodes_per_s_after_startup"] = rep.episodes_run / (rep.wall_time_s - rep.startup_s)
            rows.append(row)
        first = load_demos(rows[0]["dataset_id"])
        for row in rows[1:]:
            row["differences_from_local1"] = episode_differences(first, load_demos(row["dataset_id"]))
    local = {r["workers"]: r for r in rows if r["backend"] == "local"}
    print(f"{'backend':>8s} {'workers':>7s} {'episodes/s':>11s} {'after start-up':>15s} {'start-up s':>11s} "
          f"{'vs local same K':>16s} {'vs local 1':>11s} {'retried':>8s} {'transitions':>12s} "
          f"{'successes':>10s} {'same episodes':>14s}")
    for r in rows:
        ref = local[r["workers"]]
        r["ratio_vs_local_same_workers"] = r["episodes_per_s"] / ref["episodes_per_s"]
        r["ratio_vs_local1"] = r["episodes_per_s"] / local[1]["episodes_per_s"]
        same = "reference" if "differences_from_local1" not in r else (
            "yes" if not r["differences_from_local1"] else f"NO ({len(r['differences_from_local1'])})")
        print(f"{r['backend']:>8s} {r['workers']:7d} {r['episodes_per_s']:11.2f} "
              f"{r['episodes_per_s_after_startup']:15.2f} {r['startup_s']:11.2f} "
              f"{r['ratio_vs_local_same_workers']:15.2f}x {r['ratio_vs_local1']:10.2f}x "
              f"{r['retried_episodes']:8d} {r['transitions']:12d} {r['successes']:10d} {same:>14s}")
    identical = all(not r.get("differences_from_local1") for r in rows)
    print(f"identical datasets: {identical}")
    print(json.dumps({"benchmark": "demo_throughput", "env_id": a.env, "policy": a.policy,
                      "episodes": a.episodes, "identical_datasets": identical, "rows": rows}))


if __name__ == "__main__":
    main()
