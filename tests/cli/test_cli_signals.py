"""Signals and closed pipes in a real process: SIGTERM / SIGINT leave the arm stopped and say
so in one final line (exit 130); a reader that closes stdout (``| head``) ends the command
quietly (exit 141). Subprocesses, each with a timeout, so a hang fails the test."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from tests.cli.conftest import SIM, as_from_a_terminal

pytestmark = pytest.mark.timeout(120)

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _spawn(*argv: str, stdout=subprocess.PIPE, preexec_fn=as_from_a_terminal) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "wamctl", *argv], stdout=stdout,
                            stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
                            preexec_fn=preexec_fn)


def _communicate(proc: subprocess.Popen, timeout: float = 30.0) -> tuple[str, str]:
    """``proc.communicate(timeout)``; a process that does not end gets SIGUSR1 first (every
    thread's stack to stderr, see ``wamctl.cli.main``) and the failure shows where it hangs."""
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(2.0)
        proc.kill()
        out, err = proc.communicate()
        raise AssertionError(f"no exit within {timeout} s; its threads:\n{err[-6000:]}") from None


def _wait_for_line(proc: subprocess.Popen, needle: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if needle in line:
            return line
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"no {needle!r} on stderr (exit {proc.poll()})")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_during_gravity_comp_stops_the_arm_and_summarises(sig):
    proc = _spawn("gravity-comp", "--seconds", "0", *SIM)
    try:
        _wait_for_line(proc, "loop running")
        time.sleep(0.5)
        proc.send_signal(sig)
        out, err = _communicate(proc)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "ticks" in out and "tool drift" in out, err  # the summary was printed
    final = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert f"interrupted by {sig.name}" in final and "arm stopped" in final


def test_sigterm_during_a_hand_move_idles_the_hand():
    proc = _spawn("hand", "init", "--timeout", "600", *SIM)
    try:
        _wait_for_line(proc, "init running")
        proc.send_signal(signal.SIGTERM)
        out, err = _communicate(proc)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "Traceback" not in err
    final = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert "interrupted by SIGTERM" in final and "hand stopped: MODE IDLE" in final


def _wait_for_start_up_handler(proc: subprocess.Popen, timeout: float = 60.0) -> None:
    """Until the program has installed its start-up SIGTERM handler (``wamctl.cli.main``,
    before its imports): read from the kernel's caught-signal mask, not guessed with a sleep
    (on a loaded machine the interpreter may take seconds to get there)."""
    bit = 1 << (signal.SIGTERM - 1)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        with open(f"/proc/{proc.pid}/status") as f:
            caught = next(int(ln.split()[1], 16) for ln in f if ln.startswith("SigCgt:"))
        if caught & bit:
            return
        time.sleep(0.005)
    raise AssertionError(f"no start-up signal handler (exit {proc.poll()})")


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_during_start_up(sig):
    proc = _spawn("monitor", "--count", "100000", *SIM)
    try:
        _wait_for_start_up_handler(proc)  # the program runs; its imports and start-up follow
        proc.send_signal(sig)
        out, err = _communicate(proc)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert lines and "interrupted by" in lines[-1]


def test_closed_stdout_during_monitor():
    proc = _spawn("monitor", "--count", "100000", *SIM)
    try:
        first = proc.stdout.readline()
        assert first
        proc.stdout.close()  # the reader goes away, as `| head -1` does
        err = proc.stderr.read()
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 141, err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert "output closed" in err


def test_closed_stdout_during_dump(captures):
    proc = _spawn("dump", "--file", captures[".log"])
    try:
        assert proc.stdout.readline()
        proc.stdout.close()
        err = proc.stderr.read()
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 141 and "Traceback" not in err and "Exception ignored" not in err


@pytest.mark.skipif(not hasattr(signal, "SIGUSR1"), reason="needs SIGUSR1")
def test_sigusr1_dumps_every_thread_and_the_command_goes_on():
    proc = _spawn("gravity-comp", "--seconds", "0", *SIM)
    try:
        _wait_for_line(proc, "loop running")
        proc.send_signal(signal.SIGUSR1)
        _wait_for_line(proc, "most recent call first")  # faulthandler's header, per thread
        assert proc.poll() is None  # still running
        proc.send_signal(signal.SIGTERM)
        out, err = _communicate(proc)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "ticks" in out  # it ran on to its summary


def _sigint_ignored() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_a_program_started_with_sigint_ignored_keeps_it_ignored():
    """``nohup wamctl ... &``: Ctrl-C meant for the shell does not stop the arm's session;
    SIGTERM still does, with the same clean stop."""
    proc = _spawn("gravity-comp", "--seconds", "0", *SIM, preexec_fn=_sigint_ignored)
    try:
        _wait_for_line(proc, "loop running")
        proc.send_signal(signal.SIGINT)
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=1.0)  # still running: a lower bound on time, not an upper one
        proc.send_signal(signal.SIGTERM)
        out, err = _communicate(proc)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    final = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert "interrupted by SIGTERM" in final and "arm stopped" in final
