"""The import structure: one way (``dyngrasp`` > ``training`` > ``expert`` > ``dyngrasp_eval`` >
``dyngrasp_env``, the contracts of pyproject.toml), no cycle between modules, and function-local imports
only for the optional heavy dependencies, each with its reason."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("dyngrasp", "training", "expert", "dyngrasp_eval", "dyngrasp_env")

HEAVY = {"torch", "stable_baselines3", "sb3_contrib", "minari", "matplotlib", "imageio", "imageio_ffmpeg",
         "tensorboard", "ray", "optuna"}
"""Optional heavy dependencies that may be imported inside a function (only where they are used)."""
PULLS_HEAVY = {"training.train", "training.evaluate", "training.compare", "training.sweep", "expert.plotting"}
"""Project modules that import a :data:`HEAVY` one at module level (SB3 and torch; matplotlib's Agg)."""
DEFERRED_FOR_INTERRUPTS = {"dyngrasp/cli.py": {"expert", "training", "expert.cli_output"}}
"""Loaded inside ``dyngrasp.cli``'s functions, not at import: a Ctrl-C while the packages load ends in one
line and exit 130 (``main`` handles it; docs/reliability.md)."""
NOT_YET: set[str] = set()
"""Folders whose function-local imports are not yet checked (none: the solver's rewrite cleared its own)."""


def _strongly_connected(graph: grimp.ImportGraph) -> list[list[str]]:
    """Tarjan's strongly connected components with more than one module (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_no_import_cycle_between_modules() -> None:
    """grimp reads every import statement, function-local ones included."""
    graph = grimp.build_graph(*PACKAGES, cache_dir=None)
    assert "expert.plan" in graph.modules and "dyngrasp.cli" in graph.modules
    cycles = _strongly_connected(graph)
    detail = [
        f"{a} -> {b} (line {d['line_number']})"
        for comp in cycles
        for a in comp
        for b in graph.find_modules_directly_imported_by(a) & set(comp)
        for d in graph.get_import_details(importer=a, imported=b)
    ]
    assert not cycles, f"import cycles {cycles}: {detail}"


def test_the_cycle_finder_finds_a_cycle() -> None:
    graph = grimp.ImportGraph()
    for m in ("p.a", "p.b", "p.c"):
        graph.add_module(m)
    graph.add_import(importer="p.a", imported="p.b")
    graph.add_import(importer="p.b", imported="p.c")
    assert _strongly_connected(graph) == []
    graph.add_import(importer="p.c", imported="p.a")
    assert _strongly_connected(graph) == [["p.a", "p.b", "p.c"]]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _local_imports(path: Path) -> list[tuple[int, str, str]]:
    """``(line, absolute module, source line)`` of every import inside a function of ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    lines = path.read_text().splitlines()
    package = _module_name(path) if path.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    found = []
    for fn in ast.walk(tree):
        if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        for node in ast.walk(fn):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
                names = [".".join([*base, node.module] if node.module else base)]
            else:
                continue
            found += [(node.lineno, n, lines[node.lineno - 1]) for n in names]
    return sorted(set(found))


def test_function_local_imports_are_heavy_optional_dependencies_with_a_reason() -> None:
    wrong, silent = [], []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if any(rel.startswith(p) for p in NOT_YET):
                continue
            reasoned: set[str] = set()
            for line, module, text in _local_imports(path):
                top = module.split(".")[0]
                if top not in HEAVY and module not in PULLS_HEAVY | DEFERRED_FOR_INTERRUPTS.get(rel, set()):
                    wrong.append(f"{rel}:{line}: {text.strip()}")
                if "#" in text:
                    reasoned.add(top)
                elif top not in reasoned:  # the first local import of a package in a file says why
                    silent.append(f"{rel}:{line}: {text.strip()}")
    assert not wrong, "function-local imports of light or core modules (import them at module level):\n" + (
        "\n".join(wrong))
    assert not silent, "function-local imports without a reason comment:\n" + "\n".join(silent)


def test_the_local_import_scan_resolves_relative_imports() -> None:
    found = {m for _, m, _ in _local_imports(ROOT / "expert" / "cli.py")}
    assert found == {"expert.plotting"}


def test_import_contracts_hold() -> None:
    """pyproject.toml's [tool.importlinter] contracts (``.ci/run`` runs ``lint-imports`` too)."""
    exe = Path(sys.executable).with_name("lint-imports")
    r = subprocess.run([str(exe), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


def test_the_environments_and_the_cli_start_without_the_heavy_stacks() -> None:
    """``import dyngrasp_env`` and making an env load no solver and no learning stack; building the whole
    ``dyngrasp`` parser loads no torch, SB3, Minari or matplotlib (they come with the subcommand)."""
    code = (
        "import sys, gymnasium as gym, dyngrasp_env\n"
        "gym.make('dyngrasp/GraspLow-v0').reset(seed=0)\n"
        "env = sorted(m for m in ('casadi', 'numba', 'torch', 'stable_baselines3', 'minari', 'expert',"
        " 'training') if m in sys.modules)\n"
        "from dyngrasp.cli import build_parser\n"
        "build_parser()\n"
        "cli = sorted(m for m in ('torch', 'stable_baselines3', 'sb3_contrib', 'minari', 'matplotlib',"
        " 'tensorboard') if m in sys.modules)\n"
        "print(env, cli)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split("\n")[-2] == "[] []"
