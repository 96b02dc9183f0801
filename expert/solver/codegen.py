"""Compiled casadi functions, cached on disk: generated C, compiled once per machine, loaded in milliseconds.

casadi's own ``jit`` compiles in a temporary folder in every process (12-24 s for one phase of a Table I
OCP); here the C code of a function is compiled to a shared library named by a hash of the function's
serialisation and the compiler flags, under ``$DYNGRASP_CACHE_DIR`` (default
``~/.cache/dyngrasp/casadi``), and later processes load it with ``casadi.external``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

FLAGS = ("-O2", "-march=native", "-ffp-contract=off")
"""No FMA contraction: the compiled code rounds as casadi's virtual machine does in nearly every operation."""


def cache_dir() -> Path:
    root = os.environ.get("DYNGRASP_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "dyngrasp", "casadi"
    )
    return Path(root)


def _key(fun: ca.Function, flags: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    h.update(fun.serialize().encode())
    h.update(" ".join(flags).encode())
    h.update(ca.__version__.encode())
    return h.hexdigest()[:24]


def library(fun: ca.Function, flags: tuple[str, ...] = FLAGS) -> Path:
    """The cache's path of ``fun``'s compiled library (there or not). Its key serialises ``fun`` (a few
    milliseconds for a Table I phase): ask once, pass the path on."""
    return cache_dir() / f"{fun.name()}_{_key(fun, flags)}.so"


def is_cached(fun: ca.Function, flags: tuple[str, ...] = FLAGS) -> bool:
    """Whether ``fun`` is already compiled in the cache."""
    return library(fun, flags).exists()


def compiled(fun: ca.Function, flags: tuple[str, ...] = FLAGS, so: Path | None = None) -> ca.Function:
    """``fun`` as a compiled external function (compiled now if the cache does not hold it yet); ``so``:
    its :func:`library` path, if already known."""
    name = fun.name()
    so = so or library(fun, flags)
    if not so.exists():
        compiler = os.environ.get("CC", "gcc")
        if shutil.which(compiler) is None:
            raise RuntimeError(f"codegen: no C compiler ({compiler!r}) to compile casadi function {name!r}")
        so.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=so.parent) as tmp:
            cg = ca.CodeGenerator(f"{name}.c", {"with_header": False})
            cg.add(fun)
            cg.generate(tmp + os.sep)
            out = Path(tmp) / so.name
            subprocess.run(
                [compiler, "-shared", "-fPIC", *flags, "-o", str(out), str(Path(tmp) / f"{name}.c")],
                check=True,
                capture_output=True,
            )
            os.replace(out, so)  # atomic: a concurrent process sees the whole library or none
    return ca.external(name, str(so))
