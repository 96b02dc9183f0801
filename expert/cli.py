"""``dyngrasp`` command line: ``dyngrasp plan --task catch-low [--plot FILE] [--json]``.

Subcommands are registered in :data:`COMMANDS` (name → (add_arguments, run)); ``rollout``, ``demos``,
``demo``, ``train``, ``eval`` and ``compare`` plug in the same way.
"""

from __future__ import annotations

import argparse
import json
import sys

from dyngrasp_env.tasks import TASKS


def _add_plan(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help=f"one of: {', '.join(TASKS)}")
    p.add_argument("--object", default=None, help="object of the task (grasp-exp: shaker, bottle)")
    p.add_argument("--solver", choices=("ftcddp", "ipopt"), default="ftcddp")
    p.add_argument("--impact-speed", type=float, default=None, help="override Table I's |ẋ_r| at impact (m/s)")
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("--plot", default=None, metavar="FILE", help="write Fig. 3/4/5-style plots (PNG/PDF)")
    p.add_argument("--json", action="store_true", help="print a JSON object on stdout (summary on stderr)")


def _run_plan(a: argparse.Namespace) -> int:
    from dyngrasp_env.tasks import get_task

    try:
        task = get_task(a.task)
    except ValueError as e:
        print(f"dyngrasp plan: {e}", file=sys.stderr)
        return 2
    from .plan import plan

    res = plan(task, solver=a.solver, object_name=a.object, impact_speed=a.impact_speed,
               max_iterations=a.max_iterations)
    out = sys.stderr if a.json else sys.stdout
    print(res.summary(), file=out)
    if a.plot and res.status == "converged":
        from .plotting import plot_plan

        plot_plan(res, a.plot)
        print(f"  plots written to {a.plot}", file=out)
    if a.json:
        print(json.dumps(res.to_json()))
    return 0 if res.status == "converged" else 1


COMMANDS = {"plan": (_add_plan, _run_plan, "solve the multi-phase OCP of one Table I column")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="dyngrasp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, (add, _, helptext) in COMMANDS.items():
        add(sub.add_parser(name, help=helptext))
    a = parser.parse_args(argv)
    return COMMANDS[a.command][1](a)


if __name__ == "__main__":
    sys.exit(main())
