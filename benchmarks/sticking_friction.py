"""The friction each Table I task's impact needs to stick, against the object's: the one computation
behind the docs' figure and ``dyngrasp plan``'s message (:func:`expert.plan.required_sticking_friction`).

    python benchmarks/sticking_friction.py [--md benchmarks/results]   (the docs' table: sticking_friction.md)

Prints the markdown table; ``tests/test_docs_figures.py`` checks that the file still equals it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dyngrasp_env.tasks import TASKS
from expert.ocp import build_ocp
from expert.plan import required_sticking_friction


def table() -> str:
    """One row per task and object: the object's μ, the μ its impact needs, whether the impact sticks."""
    rows = ["| task | object | object μ | the impact needs μ ≥ | sticks |", "|---|---|---|---|---|"]
    for task in TASKS.values():
        for name, obj in task.objects.items():
            need = required_sticking_friction(build_ocp(task, object_name=name))
            rows.append(f"| {task.name} | {name} | {obj.friction:g} | {need:.3f} | "
                        f"{'yes' if need <= obj.friction else 'no: the OCP is infeasible'} |")
    return "\n".join(rows) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--md", type=Path, default=None, metavar="DIR", help="write DIR/sticking_friction.md")
    a = p.parse_args(argv)
    text = table()
    print(text, end="")
    if a.md is not None:
        a.md.mkdir(parents=True, exist_ok=True)
        (a.md / "sticking_friction.md").write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
