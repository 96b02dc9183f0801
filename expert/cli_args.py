"""Argument types and output checks shared by the ``dyngrasp`` subcommands: a bad value is rejected
while the arguments are parsed, before any work, with exit code 2 and one line naming the flag
(argparse prefixes the flag to the :class:`argparse.ArgumentTypeError`'s message)."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import yaml

from dyngrasp_env.randomization import PRESETS, make_config
from dyngrasp_eval.parallel import BACKENDS, Backend


def integer(low: int, high: int | None = None) -> Callable[[str], int]:
    """An ``int`` in ``[low, high]`` (``high`` None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            val = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if val < low or (high is not None and val > high):
            want = f">= {low}" if high is None else f"in {low}..{high}"
            raise argparse.ArgumentTypeError(f"must be {want}, got {val}")
        return val

    parse.__name__ = "integer"
    return parse


def real(low: float = -math.inf, *, strict: bool = False) -> Callable[[str], float]:
    """A finite ``float`` at least ``low`` (``strict``: greater than ``low``)."""

    def parse(text: str) -> float:
        try:
            val = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(val):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
        if val < low or (strict and val == low):
            raise argparse.ArgumentTypeError(f"must be {'>' if strict else '>='} {low:g}, got {val:g}")
        return val

    parse.__name__ = "real"
    return parse


SEED = integer(0, 2**32 - 1)
"""An episode seed (NumPy's ``SeedSequence`` takes non-negative integers)."""

RANDOMIZATION_HELP = ("none, default, hard, or a JSON/YAML dict of ranges, e.g. "
                      "'{\"preset\": \"default\", \"object_mass_scale\": [0.8, 1.2]}'")


def randomization(text: str) -> str | dict:
    """``--randomization``: a preset name or a JSON/YAML dict of ranges, checked while the arguments are
    parsed (:func:`dyngrasp_env.randomization.make_config` names a bad field and its expected form)."""
    if text in PRESETS:
        return text
    try:
        val = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise argparse.ArgumentTypeError(f"neither a preset nor a JSON/YAML dict: {e}") from None
    if not isinstance(val, dict):
        raise argparse.ArgumentTypeError(f"expected {', '.join(PRESETS)} or a dict of ranges, got {text!r}")
    try:
        make_config(val)
    except (TypeError, ValueError) as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return val



def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists():
        p = p.parent
    return p


def _probe(directory: Path, flag: str, path: Path) -> None:
    """Create and delete a file in ``directory``: the one check that holds for root and read-only mounts."""
    try:
        with tempfile.TemporaryFile(dir=directory):
            pass
    except OSError as e:
        raise ValueError(f"{flag} {path}: cannot write in {directory} ({e.strerror or e})") from None


def check_output_dir(path: str | Path, flag: str = "--out", shown: str | Path | None = None) -> None:
    """``path`` is, or can be made, a writable directory (nothing is created); errors name ``shown``."""
    path = Path(path)
    shown = path if shown is None else shown
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValueError(f"{flag} {shown}: {base} is not a directory")
    _probe(base, flag, Path(shown))


def check_output_file(path: str | Path, flag: str, suffixes: tuple[str, ...] | None = None) -> None:
    """``path`` can be written as a file (its folder exists or can be made; a known suffix)."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{flag} {path} is a directory, not a file")
    if suffixes is not None and path.suffix.lower().lstrip(".") not in suffixes:
        raise ValueError(f"{flag} {path}: unknown file type {path.suffix or '(none)'!r}; "
                         f"valid: {', '.join('.' + s for s in suffixes)}")
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{flag} {path}: the file exists and is not writable")
    check_output_dir(path.parent, flag, shown=path)


def add_backend_arguments(p: argparse.ArgumentParser, workers_help: str = "workers") -> None:
    """``--backend local|ray``, ``--workers K`` and ``--ray-address ADDR``
    (:class:`dyngrasp_eval.parallel.Backend`)."""
    p.add_argument("--backend", choices=BACKENDS, default="local",
                   help="local: worker processes on this machine; ray: Ray tasks (the ray extra)")
    p.add_argument("--workers", type=integer(1), default=None,
                   help=f"{workers_help}: local processes (default 1), or the CPUs of the Ray started "
                        "for the run (default: this machine's), or with --ray-address the tasks at once "
                        "(default: the cluster's CPUs)")
    p.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="with --backend ray: the cluster's head (HOST:PORT, ray://HOST:PORT or auto); "
                        "default: a local Ray started for the run")


def backend_from_args(a: argparse.Namespace) -> Backend:
    """The :class:`~dyngrasp_eval.parallel.Backend` of :func:`add_backend_arguments`' flags; a bad combination
    is a ``ValueError`` naming the flag."""
    try:
        return Backend(a.backend, a.workers, a.ray_address)
    except ValueError as e:
        flags = f"--backend {a.backend}" + (f" --ray-address {a.ray_address}" if a.ray_address else "")
        raise ValueError(f"{flags}: {e}") from None
