"""Workers die with their driver, and Ctrl-C stops a run at once (issue 36): a driver killed by SIGKILL
leaves no worker process behind; SIGINT (to the process group, as a terminal's Ctrl-C, or to the driver
alone) ends ``demos``/``rollout`` with 2 workers and ``train`` within about a second, with one line and
exit code 130; Ctrl-C during the expert's IPOPT plan is an interruption, not a plan that failed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl", "OPENBLAS_NUM_THREADS": "1"}

DRIVER = """
import os, sys, time
from expert.parallel import Backend, run_seeds

class Slow:
    def setup(self):
        open(os.path.join(sys.argv[1], str(os.getpid())), "w").close()

    def run(self, seed):
        time.sleep(0.05)
        return bytes(200_000)  # results that fill a pipe: a worker blocks sending to a dead driver

run_seeds(Slow(), range(100_000), Backend("local", 2), progress=False)
"""


def _alive(pid: int) -> bool:
    """``pid`` runs (a zombie, dead but not yet reaped by PID 1, does not count)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def _wait_for(cond, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, f"timed out after {timeout} s waiting for {what}"
        time.sleep(0.05)


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads process states from /proc")
def test_no_worker_outlives_a_driver_killed_by_sigkill(tmp_path):
    driver = subprocess.Popen([sys.executable, "-c", DRIVER, str(tmp_path)], env=ENV)
    try:
        _wait_for(lambda: len(list(tmp_path.iterdir())) == 2, 60, "two workers")
        workers = [int(p.name) for p in tmp_path.iterdir()]
        time.sleep(0.5)  # the workers are in the middle of their shards
        driver.kill()
        driver.wait()
        _wait_for(lambda: not any(_alive(w) for w in workers), 3, f"workers {workers} to die with the driver")
    finally:
        driver.kill()
        for p in tmp_path.iterdir():
            try:
                os.kill(int(p.name), signal.SIGKILL)
            except ProcessLookupError:
                pass


def _interrupt(argv: list[str], ready: str, cwd: Path, group: bool = True, timeout: float = 120
               ) -> tuple[int, str, float]:
    """Start ``dyngrasp argv``, wait for ``ready`` on its stderr, send SIGINT (to its process group, as a
    terminal does, or to the driver alone); return its exit code, stderr and seconds to exit."""
    err = cwd / "stderr.txt"
    with open(err, "w") as f:
        p = subprocess.Popen([sys.executable, "-m", "dyngrasp.cli", *argv], cwd=cwd, env=ENV,
                             stdout=subprocess.DEVNULL, stderr=f, start_new_session=True)
    try:
        _wait_for(lambda: ready in err.read_text() or p.poll() is not None, timeout, repr(ready))
        assert p.poll() is None, f"ended before the interrupt:\n{err.read_text()[-2000:]}"
        t0 = time.monotonic()
        os.killpg(p.pid, signal.SIGINT) if group else os.kill(p.pid, signal.SIGINT)
        rc = p.wait(timeout=30)
        return rc, err.read_text(), time.monotonic() - t0
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _assert_one_line(rc: int, stderr: str, seconds: float, command: str) -> None:
    assert rc == 130, stderr[-2000:]
    assert "Traceback" not in stderr and "Error" not in stderr, stderr[-3000:]
    last = stderr.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith(f"dyngrasp {command}: interrupted"), stderr[-2000:]
    assert seconds < 2.5, f"{seconds:.1f} s to exit after SIGINT"


@pytest.mark.parametrize("group", [True, False], ids=["ctrl-c", "kill-int-driver"])
def test_ctrl_c_stops_demos_with_two_workers_at_once(tmp_path, group, monkeypatch):
    monkeypatch.setitem(ENV, "MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    rc, err, s = _interrupt(["demos", "--env", "catch-low", "--episodes", "3000", "--workers", "2",
                             "--policy", "zero", "--dataset-id", "dyngrasp/catch-low/x-v0"], "ep/s", tmp_path,
                            group=group)
    _assert_one_line(rc, err, s, "demos")


def test_ctrl_c_stops_rollout_with_two_workers_at_once(tmp_path):
    rc, err, s = _interrupt(["rollout", "--env", "catch-low", "--episodes", "3000", "--workers", "2",
                             "--policy", "zero"], "ep/s", tmp_path)
    _assert_one_line(rc, err, s, "rollout")


def test_ctrl_c_stops_train_and_says_how_to_resume(tmp_path):
    rc, err, s = _interrupt(["train", "--env", "catch-low", "--steps", "100000", "--out", "r",
                             "--set", "eval.episodes=1"], "step/s", tmp_path)
    _assert_one_line(rc, err, s, "train")
    assert "dyngrasp train --resume r" in err


def test_main_turns_a_keyboard_interrupt_into_one_line_and_130(capsys, monkeypatch):
    from dyngrasp import cli

    def interrupted(_args):
        raise KeyboardInterrupt

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser.set_defaults(func=interrupted)
    for sub in parser._subparsers._group_actions[0].choices.values():
        sub.set_defaults(func=interrupted)
    previous = signal.getsignal(signal.SIGINT)
    try:
        rc = cli.main(["plan", "--task", "catch-low"])
    except KeyboardInterrupt:
        pytest.fail("main let the KeyboardInterrupt through (a traceback)")
    finally:
        signal.signal(signal.SIGINT, previous)  # main ignores a second Ctrl-C from then on: not this process
    assert rc == 130
    assert capsys.readouterr().err == "dyngrasp plan: interrupted\n"


def test_ctrl_c_during_the_experts_ipopt_plan_is_an_interruption(monkeypatch):
    """casadi catches a KeyboardInterrupt inside IPOPT and returns an unconverged result: ``eval --base
    expert`` reported 'no plan ... not_converged'."""
    import threading

    import casadi
    import gymnasium as gym

    import dyngrasp_env  # noqa: F401
    from expert import policy as policy_mod

    nlpsol = casadi.nlpsol

    def interrupted_nlpsol(*args, **kwargs):
        solver = nlpsol(*args, **kwargs)

        def solve(**kw):
            threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()  # while IPOPT iterates
            return solver(**kw)

        solve.stats = solver.stats
        return solve

    monkeypatch.setattr(casadi, "nlpsol", interrupted_nlpsol)
    monkeypatch.setattr(policy_mod, "_PLAN_CACHE", {})
    env = gym.make("dyngrasp/CatchLow-v0")
    with pytest.raises(KeyboardInterrupt):
        policy_mod.ExpertPolicy(env)


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="POSIX signal masks")
def test_sigint_taken_by_another_thread_is_raised_after_the_blocked_body_not_inside_it():
    """A process-directed SIGINT that an unmasked thread takes still runs the Python handler in the main
    thread; inside ``sigint_blocked`` it must wait for the body's end (an at-fork hook would swallow it)."""
    import threading

    from dyngrasp_eval.interrupts import sigint_blocked

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)  # started before the mask: takes the signal
    other.start()
    reached_end = False
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with sigint_blocked():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.2)  # the handler runs in the main thread here, unless it only notes
                reached_end = True
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, previous)
        stop.set()
        other.join()
    assert reached_end
