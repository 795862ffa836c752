"""Run one function in a forked child process while this one goes on (POSIX ``fork``).

The run folder's outputs are independent pieces of CPU work (the PNG figures, the rerun
recording) on data already in memory. :func:`start` forks a child that calls ``fn()``
and exits; the parent does its own share and then :meth:`Child.join` waits for the child
and raises if it failed, with the child's traceback in the message. A forked child
shares the parent's memory copy-on-write, so nothing is pickled or sent.

Forking is only done where it is safe and useful (:func:`available`): on Linux, with at
least two CPUs for this process, and while no other thread runs in it (a fork copies
only the calling thread, and a lock held by another thread would stay locked in the
child forever). Elsewhere callers run the same function in-process.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable

__all__ = ["available", "start", "Child", "ChildFailed"]


class ChildFailed(RuntimeError):
    """The forked child raised or died; its traceback (or signal) is in the message."""


def available() -> bool:
    """True where :func:`start` may fork: Linux, >= 2 usable CPUs, no other thread."""
    if not sys.platform.startswith("linux") or threading.active_count() != 1:
        return False
    try:
        return len(os.sched_getaffinity(0)) >= 2
    except (AttributeError, OSError):
        return (os.cpu_count() or 1) >= 2


class Child:
    """A forked child running one function (made by :func:`start`)."""

    def __init__(self, pid: int, read_fd: int, what: str) -> None:
        self.pid = pid
        self._fd = read_fd
        self.what = what
        self._done = False

    def join(self) -> None:
        """Wait for the child; raise :class:`ChildFailed` if it raised or was killed."""
        if self._done:
            return
        self._done = True
        try:
            with os.fdopen(self._fd, "rb") as fh:
                message = fh.read().decode("utf-8", "replace")
        finally:
            _, status = os.waitpid(self.pid, 0)
        if os.WIFSIGNALED(status):
            raise ChildFailed(f"{self.what}: the child process was killed by signal "
                              f"{os.WTERMSIG(status)}")
        if os.WEXITSTATUS(status) != 0:
            raise ChildFailed(f"{self.what} failed in its child process:\n{message}")

    def kill(self) -> None:
        """Stop the child (the parent was interrupted) and reap it."""
        if self._done:
            return
        self._done = True
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.waitpid(self.pid, 0)
        os.close(self._fd)


def start(fn: Callable[[], object], what: str) -> Child:
    """Fork a child that runs ``fn()`` and exits (0 on success, 1 with the traceback).

    Call only where :func:`available` is true. ``what`` names the work in errors. The
    child leaves with ``os._exit``: no ``atexit`` handler or buffered output of the parent
    runs twice.
    """
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        code = 1
        try:
            os.close(r)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent kills us
            fn()
            code = 0
        except BaseException:  # noqa: BLE001 - reported to the parent, whatever it is
            try:
                os.write(w, traceback.format_exc().encode("utf-8", "replace"))
            except OSError:
                pass
        finally:
            os._exit(code)
    os.close(w)
    return Child(pid, r, what)
