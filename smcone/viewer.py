"""Opening a recording: the rerun viewer, or the web viewer served to a browser.

The viewer is rerun-sdk's own CLI, run as a subprocess, so this module imports neither
rerun nor matplotlib (``smcone view`` starts without them); writing a recording is
:mod:`smcone.recording`'s, which re-exports these names (``recording.view``,
``recording.serve_web``). See ``docs/recording.md``, "Opening a recording".
"""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path

__all__ = ["RRD_NAME", "rrd_path", "view", "serve_web", "WebViewer"]

RRD_NAME = "run.rrd"
"""File name of the recording inside a run directory."""


def rrd_path(path: str | os.PathLike[str]) -> Path:
    """The ``.rrd`` file for ``path``: itself if it ends in ``.rrd``, else ``path/run.rrd``."""
    p = Path(path)
    return p if p.suffix == ".rrd" else p / RRD_NAME


def view(path: str | os.PathLike[str], *, wait: bool = False) -> subprocess.Popen[bytes]:
    """Open a ``.rrd`` (or a run directory's ``run.rrd``) in the rerun viewer.

    Runs ``python -m rerun FILE`` with the current interpreter, so the viewer matches
    the installed rerun-sdk.

    Parameters
    ----------
    path : path
        ``.rrd`` file or run directory.
    wait : bool
        Block until the viewer is closed.

    Returns
    -------
    subprocess.Popen

    Raises
    ------
    FileNotFoundError
        No recording at ``path``.
    """
    target = rrd_path(path)
    if not target.is_file():
        raise FileNotFoundError(f"no recording at {target}")
    proc = subprocess.Popen([sys.executable, "-m", "rerun", str(target)])
    if wait:
        proc.wait()
    return proc


@dataclasses.dataclass
class WebViewer:
    """A running ``rerun --serve-web`` process serving one recording on ``host``.

    Attributes
    ----------
    url : str
        The page to open in a browser: the web viewer, connected to the recording's gRPC
        proxy (``?url=rerun+http://HOST:PORT/proxy``).
    web_port, grpc_port : int
    process : subprocess.Popen
        The server, leader of its own process group (:meth:`close` ends the group).
    """

    url: str
    web_port: int
    grpc_port: int
    process: subprocess.Popen[bytes]
    log_path: Path

    def close(self, timeout: float = 10.0) -> None:
        """End the server's process group (SIGTERM, then SIGKILL after ``timeout`` s),
        wait until no process of it is left, and remove its log."""
        pgid = self.process.pid
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not _group_alive(pgid, self.process):
                break
            try:
                os.killpg(pgid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + timeout
            while _group_alive(pgid, self.process) and time.monotonic() < deadline:
                time.sleep(0.05)
        self.log_path.unlink(missing_ok=True)

    def __enter__(self) -> WebViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _group_alive(pgid: int, leader: subprocess.Popen[bytes]) -> bool:
    """Whether any process of group ``pgid`` is left (reaping the leader if it ended)."""
    leader.poll()
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # pragma: no cover - a foreign process took the id
        return False
    return True


def _rerun_command() -> list[str]:
    """The rerun CLI of the installed rerun-sdk: its binary if found, else ``python -m rerun``."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    except ImportError:  # pragma: no cover - rerun-sdk ships rerun_cli
        pass
    return [sys.executable, "-m", "rerun"]


def _free_port(host: str) -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def _listening(host: str, port: int) -> bool:
    try:
        with socket.create_connection((host, port), timeout=0.5):
            return True
    except OSError:
        return False


def serve_web(path: str | os.PathLike[str], *, host: str = "127.0.0.1", web_port: int = 0,
              grpc_port: int = 0, renderer: str | None = None,
              timeout: float = 60.0) -> WebViewer:
    """Serve a recording to a browser: the rerun web viewer and the file, both on ``host``.

    Runs ``rerun --serve-web --bind HOST --web-viewer-port W --port G FILE`` with the CLI
    shipped with rerun-sdk (so the viewer matches the file), in its own process group,
    and waits until both ports accept connections.

    Parameters
    ----------
    path : path
        ``.rrd`` file or run directory.
    host : str
        Address both servers bind to (default loopback only).
    web_port, grpc_port : int
        HTTP port of the viewer page and gRPC port of the recording; 0 picks free ports.
    renderer : {"webgl", "webgpu"}, optional
        Added to the URL as ``&renderer=...`` (WebGL is the one that works on software
        rasterizers).
    timeout : float, s
        Longest wait for the server to listen.

    Returns
    -------
    WebViewer
        Close it (or use it as a context manager) to stop the server.

    Raises
    ------
    FileNotFoundError
        No recording at ``path``.
    ValueError
        ``renderer`` is not ``"webgl"`` or ``"webgpu"``.
    RuntimeError
        The server exited or did not listen within ``timeout``.
    """
    target = rrd_path(path)
    if not target.is_file():
        raise FileNotFoundError(f"no recording at {target}")
    if renderer not in (None, "webgl", "webgpu"):
        raise ValueError(f"renderer must be 'webgl' or 'webgpu', got {renderer!r}")
    web_port = web_port or _free_port(host)
    grpc_port = grpc_port or _free_port(host)
    fd, log_name = tempfile.mkstemp(prefix="smcone-rerun-web-", suffix=".log")
    log_path = Path(log_name)
    cmd = [*_rerun_command(), "--serve-web", "--bind", host,
           "--web-viewer-port", str(web_port), "--port", str(grpc_port), str(target)]
    with os.fdopen(fd, "wb") as log:
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                                start_new_session=True)
    proxy = urllib.parse.quote(f"rerun+http://{host}:{grpc_port}/proxy", safe="")
    url = f"http://{host}:{web_port}/?url={proxy}" + (f"&renderer={renderer}" if renderer else "")
    server = WebViewer(url=url, web_port=web_port, grpc_port=grpc_port, process=proc,
                       log_path=log_path)
    deadline = time.monotonic() + timeout
    try:
        while not (_listening(host, web_port) and _listening(host, grpc_port)):
            if proc.poll() is not None or time.monotonic() > deadline:
                tail = log_path.read_text(errors="replace")[-2000:]
                state = f"exited with {proc.returncode}" if proc.poll() is not None \
                    else f"not listening after {timeout:g} s"
                raise RuntimeError(f"rerun web viewer {state}: {' '.join(cmd)}\n{tail}")
            time.sleep(0.1)
    except BaseException:
        server.close()
        raise
    return server
