"""``dyngrasp`` command line: plan, roll out, generate demos, run the demo, train, evaluate, compare.

    dyngrasp plan --task catch-low [--solver ipopt] [--jit auto|on|off] [--plot FILE] [--json]
    dyngrasp rollout --env dyngrasp/CatchLow-v0 --episodes 20 --seed 0 [--randomization default]
                     [--policy expert|open-loop|slide-under|random|spin-match|zero] [--video FILE] [--json]
    dyngrasp demos --env dyngrasp/CatchLow-v0 --episodes 50 --dataset-id dyngrasp/catch-low/expert-v0
    dyngrasp demo [--out out/demo]
    dyngrasp train --env dyngrasp/CatchLow-v0 --algo sac --residual --steps 50000 --seed 0 --out runs/res0
    dyngrasp eval --env dyngrasp/CatchLow-v0 --model runs/res0 --episodes 100 --randomization hard --json
    dyngrasp compare runs/expert runs/res* --out runs/compare

This module only builds the parser: each package registers its own subcommands
(:func:`expert.cli.register`, :func:`training.cli.register`), so no package imports the one above it.
``python -m dyngrasp`` runs the same. Ctrl-C (SIGINT) ends any subcommand within about a second with one
line on stderr and exit code 130, its worker processes stopped.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

INTERRUPTED = 130
"""Exit code of a run stopped by Ctrl-C (128 + SIGINT, as a shell reports it)."""


class Parser(argparse.ArgumentParser):
    """argparse with its errors as one line (``dyngrasp plan: error: argument --impact-speed: ...``), exit 2;
    ``--help`` shows the usage. Subcommand parsers are of this class too (argparse's ``parser_class``)."""

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message}\n")


class UsageError(SystemExit):
    """A subcommand's ``SystemExit("message")`` as exit code 2 (its message already printed on stderr);
    ``str()`` is still the message."""

    def __init__(self, message: str) -> None:
        super().__init__(2)
        self.message = message

    def __str__(self) -> str:
        return self.message


def build_parser() -> argparse.ArgumentParser:
    """The ``dyngrasp`` parser with every package's subcommands (each sets ``func``)."""
    from expert import cli as expert_cli  # here, not at import: a Ctrl-C while they load is handled by main
    from training import cli as training_cli  # likewise

    parser = Parser(prog="dyngrasp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    expert_cli.register(sub)
    training_cli.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one subcommand; a bad input it reports as an exception ends with exit code 2 and one line,
    Ctrl-C with exit code 130 and one line (``dyngrasp demos: interrupted``).

    With ``--json`` everything the work prints goes to stderr and stdout carries the subcommand's one
    JSON document (:mod:`expert.cli_output`)."""
    command = "dyngrasp"
    try:
        a = build_parser().parse_args(argv)
        command = f"dyngrasp {a.command}"
        return _run(a)
    except KeyboardInterrupt as e:
        if threading.current_thread() is threading.main_thread():  # a second Ctrl-C does not stop the exit
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(f"{command}: interrupted" + (f"; {e}" if str(e) else ""), file=sys.stderr)
        return INTERRUPTED


def _run(a: argparse.Namespace) -> int:
    from expert.cli_output import json_stdout

    try:
        with json_stdout(getattr(a, "json", False)):
            return a.func(a)
    except (ValueError, FileNotFoundError, FileExistsError, RuntimeError) as e:
        print(f"dyngrasp {a.command}: {e}", file=sys.stderr)
        return 2
    except SystemExit as e:
        if not isinstance(e.code, str):
            raise
        line = e.code if e.code.startswith("dyngrasp") else f"dyngrasp {a.command}: {e.code}"
        print(line, file=sys.stderr)
        raise UsageError(e.code) from None


if __name__ == "__main__":
    sys.exit(main())
