"""Keeping `irmkg serve`'s helper processes (the trainer, the local sim worker) running.

A child that exits while the service runs — killed, out of memory, crashed — is started again after a
back-off (1 s, doubling to 30 s; back to 1 s once it has run for a minute), and each exit is logged with
its code. Without this a dead trainer left its session "running" and every later upload queued for good.

Each child's stdin is a pipe whose other end only `serve` holds (`lifeline`): when `serve` dies, even by
SIGKILL (the OOM killer), the pipe closes and the child stops as on SIGTERM. Running in their own session,
the children would otherwise live on, and the next `serve` would start a second trainer and worker."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

log = logging.getLogger("irmkg.supervisor")


@dataclass
class Child:
    name: str
    argv: Sequence[str]
    env: Mapping[str, str] | None = None
    proc: subprocess.Popen | None = None
    restarts: int = 0
    started_at: float = 0.0
    backoff_s: float = 1.0
    due_at: float | None = field(default=None)  # when a restart is due, after an exit

    def start(self) -> None:
        # Its own session: a Ctrl-C in the terminal (SIGINT to the whole foreground group) reaches only
        # `serve`, which drains the API and then stops its children itself. Otherwise each child stopped on
        # its own while the API drained (up to 20 s), was taken for a crash and restarted meanwhile.
        if self.proc is not None and self.proc.stdin is not None:
            self.proc.stdin.close()  # the lifeline of the run that exited
        self.proc = subprocess.Popen(list(self.argv), env=dict(self.env) if self.env is not None else None,
                                     start_new_session=True, stdin=subprocess.PIPE)
        self.started_at, self.due_at = time.monotonic(), None


def lifeline() -> None:
    """In a supervised child (`--stop-when-stdin-closes`): stop as on SIGTERM once stdin reaches end of file,
    which is when the supervisor exits, however it died. (The sim worker has its own copy: app and sim_worker
    share no code.)"""
    def watch() -> None:
        # The file descriptor itself, not sys.stdin: a daemon thread blocked in a buffered read holds the
        # buffer's lock, and the interpreter aborts on it at exit ("could not acquire lock for <stdin>").
        while os.read(0, 4096):
            pass
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="lifeline", daemon=True).start()


class Supervisor:
    """Starts the children and restarts any that exit until `stop`, which terminates them all."""

    MAX_BACKOFF_S = 30.0
    STEADY_S = 60.0  # a child that ran this long restarts after the shortest back-off again

    def __init__(self, children: Sequence[Child], poll_s: float = 0.5) -> None:
        self.children = list(children)
        self.poll_s = poll_s
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="supervisor", daemon=True)

    def start(self) -> None:
        for child in self.children:
            child.start()
        self._thread.start()

    def _watch(self) -> None:
        while not self._stopping.wait(self.poll_s):
            now = time.monotonic()
            for child in self.children:
                if child.due_at is None and child.proc is not None and (code := child.proc.poll()) is not None:
                    if now - child.started_at >= self.STEADY_S:
                        child.backoff_s = 1.0
                    child.due_at = now + child.backoff_s
                    log.warning("%s (pid %s) exited with code %s; restarting in %.0f s",
                                child.name, child.proc.pid, code, child.backoff_s)
                    child.backoff_s = min(child.backoff_s * 2, self.MAX_BACKOFF_S)
                elif child.due_at is not None and now >= child.due_at and not self._stopping.is_set():
                    child.start()
                    child.restarts += 1
                    log.warning("%s restarted (pid %s, restart %d)", child.name, child.proc.pid, child.restarts)

    def stop(self, timeout_s: float = 60.0) -> None:
        """Stop watching, then terminate every child (SIGTERM, on which each stops cleanly) and kill any
        still running after `timeout_s`."""
        self._stopping.set()
        if self._thread.is_alive():
            self._thread.join()
        live = [c.proc for c in self.children if c.proc is not None and c.proc.poll() is None]
        for proc in live:
            proc.terminate()
        for proc in live:
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                proc.kill()
