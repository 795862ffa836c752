"""Run one function in a forked child process while this one goes on (POSIX ``fork``).

The run folder's outputs are independent pieces of CPU work (the PNG figures, the rerun
recording). :func:`start` forks a child that calls ``fn()`` and exits; the parent does
its own share and then :meth:`Child.join` waits for the child and raises if it failed
(:class:`ChildFailed`, with the child's error in the message and its traceback as a
note). A forked child shares the parent's memory copy-on-write: data that exists at the
fork is not sent.

Forking is only done where it is safe and useful (:func:`available`): on Linux, with at
least two CPUs for this process, and while no other thread runs in it (a fork copies
only the calling thread, and a lock held by another thread would stay locked in the
child forever). Elsewhere callers run the same function in-process.

A child forked *before* its data exists (to import and set up while this process still
computes) gets the data later through a :class:`Mailbox`: one pickle in an anonymous
in-memory file, and one small notice per receiver on its own pipe, so posting never
blocks on a receiver that is still busy. A receiver whose mailbox is closed unposted
(the parent failed or was killed) gets None and leaves.

A child ignores SIGINT (Ctrl-C reaches the whole foreground group; the parent, told by
its own ``KeyboardInterrupt``, kills the child) and dies with SIGTERM and when its parent
dies (``PR_SET_PDEATHSIG``: a parent killed with SIGKILL leaves no child running).
"""

from __future__ import annotations

import ctypes
import functools
import os
import pickle
import signal
import struct
import sys
import threading
import traceback
from collections.abc import Callable

__all__ = ["available", "start", "Child", "ChildFailed", "Mailbox"]


class ChildFailed(RuntimeError):
    """A forked child raised or died; its error (or signal) is in the message.

    Where the child raised an ``Exception`` whose class can be combined with this one,
    the exception raised in the parent is an instance of both (``except ValueError``
    still catches a ``ValueError`` raised in the child); ``origin`` is that class (None
    for a signal or a class that cannot be combined). The child's traceback is a note
    (``__notes__``), printed with the parent's traceback.
    """

    origin: type[BaseException] | None = None
    child_traceback: str = ""


@functools.cache
def _failure_class(origin: type[BaseException]) -> type[ChildFailed]:
    """``ChildFailed`` combined with the child's exception class (ChildFailed alone where
    the two cannot be combined: an ``OSError`` or a class with an instance layout of its
    own, a ``BaseException`` that is not an ``Exception``)."""
    if not issubclass(origin, Exception) or issubclass(origin, ChildFailed):
        return ChildFailed
    try:
        return type(f"ChildFailed[{origin.__name__}]", (ChildFailed, origin),
                    {"__init__": ChildFailed.__init__, "__str__": ChildFailed.__str__,
                     "__module__": __name__, "__qualname__": "ChildFailed"})
    except TypeError:
        return ChildFailed


def _failed(message: str, origin: type[BaseException] | None, tb: str) -> ChildFailed:
    err = (_failure_class(origin) if origin is not None else ChildFailed)(message)
    err.origin = origin
    err.child_traceback = tb
    if tb:
        err.add_note(f"in the child process:\n{tb.rstrip()}")
    return err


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

    def __init__(self, pid: int, read_fd: int, what: str, group: bool = False) -> None:
        self.pid = pid
        self._fd = read_fd
        self.what = what
        self._group = group
        self._done = False

    def join(self) -> None:
        """Wait for the child; raise :class:`ChildFailed` if it raised or was killed.

        Interrupted while waiting (``KeyboardInterrupt``, SIGTERM), it raises that and
        leaves the child to :meth:`kill`."""
        if self._done:
            return
        parts = []
        while True:  # until the child exits (or closes its end)
            part = os.read(self._fd, 65536)
            if not part:
                break
            parts.append(part)
        self._done = True
        self._close()
        _, status = os.waitpid(self.pid, 0)
        if os.WIFSIGNALED(status):
            raise ChildFailed(f"{self.what}: the child process was killed by signal "
                              f"{os.WTERMSIG(status)}")
        if os.WEXITSTATUS(status) != 0:
            report = b"".join(parts)
            try:
                origin, message, tb = pickle.loads(report)
            except Exception:  # noqa: BLE001 - a report cut short: say what there is
                origin, message, tb = None, (f"{self.what} failed in its child process "
                                             f"(exit status {os.WEXITSTATUS(status)})"), \
                    report.decode("utf-8", "replace")
            raise _failed(message, origin, tb)

    def kill(self) -> None:
        """Stop the child (the parent was interrupted) and reap it; with ``group``, also
        every process the child forked (they share its process group). No-op once
        :meth:`join` returned or raised the child's failure."""
        if self._done:
            return
        self._done = True
        try:
            if self._group:
                os.killpg(self.pid, signal.SIGKILL)
            else:
                os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        os.waitpid(self.pid, 0)
        self._close()

    def _close(self) -> None:
        if self._fd >= 0:  # once: the number may be another file's afterwards
            os.close(self._fd)
            self._fd = -1


_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """In a child: SIGKILL when the parent dies (Linux ``prctl``), also if it already did."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL),
                                                0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # died between the fork and the prctl
        os._exit(1)


def _report(exc: BaseException, what: str) -> bytes:
    """What a failed child writes to its pipe: (origin class, message, traceback)."""
    tb = traceback.format_exc()
    if isinstance(exc, ChildFailed):  # a grandchild's failure, passed on as it is
        origin, message, tb = exc.origin, str(exc), exc.child_traceback or tb
    else:
        origin = type(exc)
        message = f"{what} failed in its child process: {origin.__name__}: {exc}"
    for first in (origin, None):
        try:
            return pickle.dumps((first, message, tb))
        except Exception:  # noqa: BLE001 - a class pickle cannot name: the text only
            continue
    return tb.encode("utf-8", "replace")


def start(fn: Callable[[], object], what: str, *, group: bool = False) -> Child:
    """Fork a child that runs ``fn()`` and exits (0 on success, 1 with its error).

    Call only where :func:`available` is true. ``what`` names the work in errors. The
    child leaves with ``os._exit``: no ``atexit`` handler or buffered output of the parent
    runs twice. ``group``: the child leads a process group of its own, so that
    :meth:`Child.kill` also stops the processes it forks in turn.
    """
    parent = os.getpid()
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        code = 1
        try:
            if group:
                os.setpgid(0, 0)
            os.close(r)
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the parent kills us
            signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's handler
            _die_with_parent(parent)
            fn()
            code = 0
        except BaseException as exc:  # noqa: BLE001 - reported to the parent, whatever it is
            try:
                report = memoryview(_report(exc, what))
                while report:
                    report = report[os.write(w, report):]
            except BaseException:  # noqa: BLE001 - the parent sees the exit status
                pass
        finally:
            os._exit(code)
    os.close(w)
    if group:
        try:  # also here: a kill() right after the fork must find the group
            os.setpgid(pid, pid)
        except (PermissionError, ProcessLookupError):
            pass  # the child set it already (or is gone: join() tells)
    return Child(pid, r, what, group)


_NOTICE = struct.Struct("<Q")  # the payload's length in bytes


class Mailbox:
    """One object posted by this process to ``receivers`` processes it forks later.

    Make it before forking the receivers. Receiver ``i`` calls :meth:`receive` (``i``);
    this process calls :meth:`post` once, or :meth:`close` to send nothing. The object
    is pickled once into an anonymous in-memory file (``memfd``) that every receiver
    reads; each receiver's pipe only carries the payload's length, which fits in the pipe
    at once: posting never waits for a receiver.
    """

    def __init__(self, receivers: int) -> None:
        self._data = os.memfd_create("smcone-mailbox", os.MFD_CLOEXEC)
        self._pipes = [os.pipe() for _ in range(receivers)]
        self._owner = os.getpid()

    def post(self, obj: object) -> None:
        """Send ``obj`` to every receiver (in the process that made the mailbox)."""
        blob = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
        view = memoryview(blob)
        done = 0
        while done < len(view):
            done += os.pwrite(self._data, view[done:], done)
        for _, w in self._pipes:
            try:
                os.write(w, _NOTICE.pack(len(blob)))
            except BrokenPipeError:
                pass  # that receiver is gone; joining it tells why
        self.close()

    def close(self) -> None:
        """Close this process's ends: a receiver still waiting then gets None."""
        for r, w in self._pipes:
            for fd in (r, w):
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._pipes = [(-1, -1) for _ in self._pipes]
        if self._data >= 0:  # once: the number may be another file's afterwards
            os.close(self._data)
            self._data = -1

    def forked(self) -> None:
        """In a forked process (a receiver, or one that forks receivers): close the
        copies of the write ends, which would otherwise keep a receiver's pipe open
        after the poster is gone. Idempotent."""
        if os.getpid() == self._owner:
            raise RuntimeError("Mailbox.forked() is for the forked processes")
        for k, (r, w) in enumerate(self._pipes):
            if w >= 0:
                os.close(w)
                self._pipes[k] = (r, -1)

    def receive(self, i: int) -> object | None:
        """In receiver ``i`` (a forked process): wait for the object; None if the
        mailbox was closed without one. Closes every other end this process holds."""
        self.forked()
        mine = self._pipes[i][0]
        for j, (r, _) in enumerate(self._pipes):
            if j != i and r >= 0:
                os.close(r)
        self._pipes = [(-1, -1) for _ in self._pipes]
        try:
            head = b""
            while len(head) < _NOTICE.size:
                part = os.read(mine, _NOTICE.size - len(head))
                if not part:
                    return None
                head += part
            (size,) = _NOTICE.unpack(head)
            blob = bytearray(size)
            view = memoryview(blob)
            got = 0
            while got < size:
                n = os.preadv(self._data, [view[got:]], got)
                if n == 0:
                    raise EOFError("the mailbox's payload is shorter than announced")
                got += n
            return pickle.loads(blob)
        finally:
            os.close(mine)
            os.close(self._data)
            self._data = -1
