"""`irmkg serve`'s helper processes are restarted when they die, and stopped with the service."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from app.supervisor import Child, Supervisor

SLEEPER = [sys.executable, "-c", "import time; time.sleep(120)"]


def wait_for(check, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if check():
            return True
        time.sleep(0.05)
    return False


def test_a_killed_child_is_restarted_and_stop_ends_every_child(caplog):
    trainer, worker = Child("trainer", SLEEPER), Child("sim worker", SLEEPER)
    supervisor = Supervisor([trainer, worker], poll_s=0.05)
    supervisor.start()
    try:
        first, other = trainer.proc.pid, worker.proc.pid
        os.kill(first, signal.SIGKILL)
        assert wait_for(lambda: trainer.restarts == 1 and trainer.proc.poll() is None)
        assert trainer.proc.pid != first and worker.proc.pid == other and worker.restarts == 0
        assert any("trainer (pid %d) exited with code -9" % first in r.getMessage() for r in caplog.records)
    finally:
        supervisor.stop(timeout_s=5)
    assert trainer.proc.poll() is not None and worker.proc.poll() is not None
    time.sleep(0.2)
    assert trainer.restarts == 1  # nothing is restarted once stopping


def test_a_child_that_keeps_dying_is_restarted_with_a_growing_back_off():
    crasher = Child("trainer", [sys.executable, "-c", "raise SystemExit(3)"])
    supervisor = Supervisor([crasher], poll_s=0.05)
    supervisor.start()
    try:
        assert wait_for(lambda: crasher.restarts >= 2, timeout_s=15)
        assert crasher.backoff_s >= 4.0  # 1 s, then 2 s, then 4 s
    finally:
        supervisor.stop(timeout_s=5)


def test_children_run_in_their_own_session_so_a_terminal_ctrl_c_reaches_only_serve():
    child = Child("trainer", SLEEPER)
    supervisor = Supervisor([child], poll_s=0.05)
    supervisor.start()
    try:
        assert os.getpgid(child.proc.pid) != os.getpgid(0) and os.getsid(child.proc.pid) == child.proc.pid
    finally:
        supervisor.stop(timeout_s=5)
    assert child.proc.poll() is not None and child.restarts == 0


def _lifeline_child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "from app.supervisor import lifeline; lifeline()\n" + code],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_child_on_a_lifeline_exits_cleanly_while_its_supervisor_lives():
    # the watching thread is still blocked on stdin when the child ends: the interpreter must not abort on it
    child = _lifeline_child("import time; time.sleep(0.3); print('done')")
    child.wait(timeout=30)  # stdin stays open: the supervisor lives on
    out, err = child.stdout.read(), child.stderr.read()
    child.stdin.close()
    assert child.returncode == 0 and out == "done\n" and err == "", err


def test_a_child_on_a_lifeline_stops_as_on_sigterm_when_its_supervisor_goes():
    child = _lifeline_child("import signal, sys, time\n"
                            "signal.signal(signal.SIGTERM, lambda *_: (print('stopping'), sys.exit(0)))\n"
                            "print('ready', flush=True)\ntime.sleep(60)")
    assert child.stdout.readline() == "ready\n"
    started = time.monotonic()
    child.stdin.close()  # what the kernel does when the supervisor dies, however it died
    child.wait(timeout=30)
    out, err = child.stdout.read(), child.stderr.read()
    assert child.returncode == 0 and out == "stopping\n" and err == "" and time.monotonic() - started < 10, err
