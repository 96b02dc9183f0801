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
    """SIGINT held back while the body runs (e.g. ``Process.start()``) and handled as before once it ends.

    Two layers: the signal is masked in this thread, so a child forked meanwhile starts with it blocked
    and decides itself; and the Python handler only notes it, because a process-directed SIGINT that
    another thread (tqdm's monitor, a BLAS pool) takes still runs the handler in the main thread, inside
    the body, where an at-fork hook would swallow its ``KeyboardInterrupt``."""
    seen: list[tuple[int, object]] = []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.getsignal(signal.SIGINT)
    if main:
        signal.signal(signal.SIGINT, lambda signum, frame: seen.append((signum, frame)))
    masked = hasattr(signal, "pthread_sigmask")  # POSIX
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT}) if masked else None
    try:
        yield
    finally:
        if masked:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        if main:
            signal.signal(signal.SIGINT, previous)
    if seen:
        if callable(previous):
            previous(*seen[0])
        elif previous == signal.SIG_DFL:
            raise KeyboardInterrupt
