"""Ctrl-C that stays Ctrl-C: a ``KeyboardInterrupt`` that some code swallows is noted and raised again.

Two places swallow one: casadi catches the ``KeyboardInterrupt`` raised inside an IPOPT solve and returns
an unconverged result (``NonIpopt_Exception_Thrown``), and Python ignores one raised in its at-fork hooks
(``Exception ignored in: <function _releaseLock>``) while a worker process is started.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def sigint_noted() -> Iterator[Callable[[], bool]]:
    """While the body runs, every SIGINT is noted and then handled as before (``KeyboardInterrupt``); the
    function it yields says whether one came. Outside the main thread (no handlers there) it notes
    nothing. Raise ``KeyboardInterrupt`` where it returns ``True`` and the exception may have been lost."""
    seen: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum: int, frame: object) -> None:
        seen.append(signum)
        if callable(previous):
            previous(signum, frame)
        elif previous == signal.SIG_DFL:
            raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)
    try:
        yield lambda: bool(seen)
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT held back from this thread while the body runs (e.g. ``Process.start()``: a child forked
    meanwhile starts with it blocked and decides itself); delivered when the body ends."""
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
