"""Headless Chromium driven over the DevTools protocol, for the rerun web viewer tests.

A light client: Chromium from the system (Debian's ``chromium`` package, installed by
``.ci/run``), one page, ``Page.captureScreenshot`` and ``Runtime.evaluate`` over a
websocket (``websocket-client``, in the ``dev`` extra). Every wait is bounded; the
browser runs in its own process group, which :meth:`Chromium.close` ends, and its
profile is a fresh temporary directory, removed on close.

Also a command that regenerates the screenshots shown in ``docs/recording.md``::

    python tests/browser.py docs            # runs quadrotor_mujoco, writes docs/img/*.png

and the pixel readings the browser test asserts (:func:`read_viewer`).
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import websocket  # websocket-client, in the dev extra

__all__ = ["default_wait", "find_chromium", "Chromium", "ViewerReading", "read_viewer",
           "wait_for_viewer", "screenshot_run", "CHROMIUM_FLAGS", "WINDOW"]

WINDOW = (1920, 1080)
"""Viewport of the screenshots, CSS px (device scale factor 1)."""

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync",
                  "--enable-unsafe-swiftshader", "--hide-scrollbars", "--mute-audio")
"""Flags that work on a machine with no GPU and a closed network (without the
background-networking ones Chromium floods the network with requests)."""


def default_wait(idle_s: float) -> float:
    """Bound of the wait for the viewer to load: ``$SMCONE_BROWSER_WAIT`` if set, else
    ``idle_s`` scaled by the machine's load (1-min load average per core, at least 1),
    at most 600 s. The viewer renders on the CPU (software rasterizer)."""
    env = os.environ.get("SMCONE_BROWSER_WAIT")
    if env:
        return float(env)
    load = os.getloadavg()[0] / (os.cpu_count() or 1)
    return min(600.0, idle_s * max(1.0, load))


def find_chromium() -> str | None:
    """Path of a Chromium binary: ``$SMCONE_CHROMIUM``, else ``chromium`` / ``chromium-browser``
    / ``google-chrome`` on ``PATH``; None if there is none."""
    env = os.environ.get("SMCONE_CHROMIUM")
    if env:
        return env if Path(env).is_file() else None
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        path = shutil.which(name)
        if path:
            return path
    return None


class Chromium:
    """One headless Chromium with one page, driven over the DevTools protocol.

    Parameters
    ----------
    binary : str
    url : str
        The page to open (given on the command line: navigating an open page from
        ``about:blank`` to another site swaps its renderer and detaches the session).
    window : (int, int)
        Viewport width and height, px.
    timeout : float, s
        Longest wait for the browser to start and for any one protocol reply.
    """

    def __init__(self, binary: str, url: str = "about:blank", *, window: tuple[int, int] = WINDOW,
                 timeout: float = 90.0):
        self._profile = Path(tempfile.mkdtemp(prefix="smcone-chromium-"))
        self._timeout = timeout
        self._id = 0
        self._ws: Any = None
        cmd = [binary, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
               "--remote-debugging-address=127.0.0.1", "--remote-debugging-port=0",
               f"--window-size={window[0]},{window[1]}", url]
        self._log = open(self._profile.parent / f"{self._profile.name}.log", "wb")  # noqa: SIM115
        # Its own TMPDIR inside the profile: Chromium leaves org.chromium.* folders there.
        tmp = self._profile / "tmp"
        tmp.mkdir()
        self.process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log,
                                        stderr=self._log, start_new_session=True,
                                        env={**os.environ, "TMPDIR": str(tmp)})
        try:
            port = self._devtools_port()
            deadline = time.monotonic() + timeout
            page = None
            while page is None:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list",
                                            timeout=timeout) as r:
                    targets = json.load(r)
                page = next((t for t in targets if t.get("type") == "page"), None)
                if page is None:
                    if time.monotonic() > deadline:
                        raise RuntimeError("Chromium opened no page")
                    time.sleep(0.2)
            self._ws = websocket.create_connection(page["webSocketDebuggerUrl"],
                                                   suppress_origin=True, timeout=timeout)
            self.call("Emulation.setDeviceMetricsOverride", width=window[0], height=window[1],
                      deviceScaleFactor=1, mobile=False)
        except BaseException:
            self.close()
            raise

    def _devtools_port(self) -> int:
        f = self._profile / "DevToolsActivePort"
        deadline = time.monotonic() + self._timeout
        while True:
            if self.process.poll() is not None:
                raise RuntimeError(f"Chromium exited with {self.process.returncode}: "
                                   f"{self.log_tail()}")
            lines = f.read_text().split() if f.is_file() else []
            if len(lines) >= 2:
                return int(lines[0])
            if time.monotonic() > deadline:
                raise RuntimeError(f"Chromium did not open its DevTools port within "
                                   f"{self._timeout:g} s")
            time.sleep(0.1)

    @property
    def profile(self) -> Path:
        """The browser's temporary profile (and TMPDIR), removed by :meth:`close`."""
        return self._profile

    def log_tail(self, n: int = 2000) -> str:
        p = self._profile.parent / f"{self._profile.name}.log"
        return p.read_text(errors="replace")[-n:] if p.is_file() else ""

    def call(self, method: str, *, timeout: float | None = None, **params: Any) -> dict:
        """Send one DevTools command and return its ``result`` (events are skipped).

        ``timeout`` (s, default the browser's) bounds the wait for the reply.
        """
        self._id += 1
        wait = self._timeout if timeout is None else max(0.1, min(timeout, self._timeout))
        self._ws.settimeout(wait)
        self._ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            try:
                msg = json.loads(self._ws.recv())
            except websocket.WebSocketTimeoutException as exc:
                raise TimeoutError(f"{method}: no reply within {wait:g} s") from exc
            if msg.get("id") == self._id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
        raise TimeoutError(f"{method}: no reply within {wait:g} s")

    def screenshot(self, timeout: float | None = None) -> np.ndarray:
        """The page as an RGB array of shape (height, width, 3), uint8."""
        from PIL import Image

        data = base64.b64decode(self.call("Page.captureScreenshot", timeout=timeout,
                                          format="png")["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    def text(self, timeout: float | None = None) -> str:
        """``document.body.innerText`` (the rerun page puts crash messages there)."""
        res = self.call("Runtime.evaluate", timeout=timeout,
                        expression="document.body ? document.body.innerText : ''",
                        returnByValue=True)
        return str(res.get("result", {}).get("value", ""))

    def close(self) -> None:
        """Close the socket, end the browser's process group, remove its profile."""
        if self._ws is not None:
            try:
                self._ws.close()
            except Exception:  # noqa: BLE001 - closing a dead socket
                pass
            self._ws = None
        # End the whole group (renderer, GPU and zygote processes outlive the leader) and
        # wait until none of it is left.
        from smcone.viewer import _group_alive

        for sig in (signal.SIGTERM, signal.SIGKILL):
            if not _group_alive(self.process.pid, self.process):
                break
            try:
                os.killpg(self.process.pid, sig)
            except ProcessLookupError:
                break
            deadline = time.monotonic() + 10.0
            while _group_alive(self.process.pid, self.process) and time.monotonic() < deadline:
                time.sleep(0.05)
        self._log.close()
        (self._profile.parent / f"{self._profile.name}.log").unlink(missing_ok=True)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------ pixel reading


def _near(img: np.ndarray, rgb: tuple[int, int, int] | list[int], tol: int) -> np.ndarray:
    return np.all(np.abs(img.astype(int) - np.asarray(rgb, dtype=int)) <= tol, axis=-1)


@dataclasses.dataclass
class ViewerReading:
    """What a screenshot of the default layout shows (see :func:`read_viewer`).

    Attributes
    ----------
    crashed : bool
        The page says "Rerun has crashed" or "An error occurred".
    rotor_px : dict
        Pixels of each rotor colour in the 3D panel.
    u_limit_rows : (int, int) or None
        Pixel rows of the ``+max|u|`` and ``−max|u|`` lines in the Input panel.
    u_extent : float
        Vertical extent of the ``u`` trace (all its columns together) as a fraction of the
        distance between the ``±max|u|`` lines (0 if not found).
    u_envelope : float
        Fraction of the trace's columns in which it spans at least half that distance
        (the envelope is drawn along the run, not only at a few spikes).
    u_columns : int
        Columns in which the ``u`` trace was found.
    """

    crashed: bool
    rotor_px: dict[str, int]
    u_limit_rows: tuple[int, int] | None
    u_extent: float
    u_envelope: float
    u_columns: int

    @property
    def loaded(self) -> bool:
        return (not self.crashed and self.u_limit_rows is not None and self.u_columns > 100
                and all(v > 0 for v in self.rotor_px.values()))


def read_viewer(img: np.ndarray, text: str, *, u_rgb: list[int], limit_rgb: list[int],
                rotor_rgba: dict[str, Any], background: tuple[int, int, int] | None = None,
                ) -> ViewerReading:
    """Read a screenshot of the recording's default layout.

    The layout is the one of :func:`smcone.recording.build_blueprint` (left column 2/7
    of the width with the 3D view on top, middle column 3/7). The 3D panel is searched
    for each rotor's colour blended over the panel background (its alpha honoured, with
    a tolerance for shading); the middle column for the ``±max|u|`` lines (rows where
    their colour runs over half the column) and the ``u`` trace between them.

    Parameters
    ----------
    img : ndarray, shape (H, W, 3), uint8
    text : str
        The page's text (crash messages).
    u_rgb, limit_rgb : list of int
        Colours of ``/input/u`` and of the ``±max|u|`` lines.
    rotor_rgba : dict
        Rotor name -> RGBA in 0..1 (the MJCF ``rgba``).
    background : (int, int, int), optional
        3D panel background; default: the most common colour of the panel.

    Returns
    -------
    ViewerReading
    """
    h, w, _ = img.shape
    if h < 50 or w < 50:
        return ViewerReading("Rerun has crashed" in text or "An error occurred" in text,
                             dict.fromkeys(rotor_rgba, 0), None, 0.0, 0.0, 0)
    crashed = "Rerun has crashed" in text or "An error occurred" in text
    # 3D panel: top of the left column (below the top bar, above the text log).
    panel = img[int(0.06 * h):int(0.45 * h), int(0.01 * w):int(0.27 * w)]
    if background is None:
        packed = (panel[..., 0].astype(np.int64) << 16) | (panel[..., 1].astype(np.int64) << 8) \
            | panel[..., 2]
        vals, counts = np.unique(packed, return_counts=True)
        v = int(vals[np.argmax(counts)])
        background = (v >> 16 & 255, v >> 8 & 255, v & 255)
    rotor_px = {}
    for name, rgba in rotor_rgba.items():
        c = np.asarray(rgba[:3], dtype=float) * 255
        a = float(rgba[3]) if len(rgba) > 3 else 1.0
        blended = np.clip(a * c + (1 - a) * np.asarray(background, dtype=float), 0, 255)
        # Shading darkens/lightens: accept the same hue direction within a tolerance.
        rotor_px[name] = int(_near(panel, blended.round().astype(int).tolist(), 40).sum())
    # Input panel: middle column.
    x0, x1 = int(2 / 7 * w) + 10, int(5 / 7 * w) - 10
    mid = img[:, x0:x1]
    lim = _near(mid, limit_rgb, 30)
    rows = np.flatnonzero(lim.sum(axis=1) > 0.5 * (x1 - x0))
    u_limit_rows = None
    extent, envelope, u_cols = 0.0, 0.0, 0
    if len(rows) >= 2:
        top, bottom = int(rows.min()), int(rows.max())
        if bottom - top > 10:
            u_limit_rows = (top, bottom)
            band = _near(mid[max(0, top - 3):bottom + 4], u_rgb, 40)
            cols = np.flatnonzero(band.any(axis=0))
            u_cols = len(cols)
            if u_cols:
                rows_hit = np.flatnonzero(band.any(axis=1))
                extent = (rows_hit.max() - rows_hit.min() + 1) / (bottom - top)
                per_col = [np.ptp(np.flatnonzero(band[:, j])) + 1 for j in cols]
                envelope = float(np.mean(np.asarray(per_col) >= 0.5 * (bottom - top)))
    return ViewerReading(crashed, rotor_px, u_limit_rows, float(extent), envelope, u_cols)


def wait_for_viewer(browser: Chromium, *, timeout: float, poll: float = 3.0,
                    **read_kwargs: Any) -> tuple[np.ndarray, ViewerReading, float]:
    """Poll screenshots of the browser's page until the viewer has loaded and is still.

    Loaded: :attr:`ViewerReading.loaded`, and the same reading on two consecutive polls
    (the data has finished streaming). Every DevTools call is bounded by the time left,
    so the whole wait takes at most ``timeout`` + 10 s (the final text read).

    Returns
    -------
    (image, reading, seconds)
        The last screenshot, its reading (with the page's text read after the last
        screenshot), the time waited. ``reading.loaded`` is False if ``timeout`` passed
        first.
    """
    t0 = time.monotonic()
    deadline = t0 + timeout

    def left() -> float:
        return max(1.0, deadline - time.monotonic())

    prev: ViewerReading | None = None
    img = np.zeros((1, 1, 3), np.uint8)
    reading = read_viewer(img, "", **read_kwargs)
    while time.monotonic() < deadline:
        time.sleep(min(poll, left()))
        try:
            img = browser.screenshot(left())
        except TimeoutError:  # the page is busy rendering: try again while time is left
            continue
        reading = read_viewer(img, "", **read_kwargs)
        if reading.loaded and prev is not None and prev.loaded \
                and prev.u_limit_rows == reading.u_limit_rows \
                and abs(prev.u_envelope - reading.u_envelope) < 0.02:
            break
        prev = reading
    # The page's script is blocked while the viewer loads; ask for its text once at the end.
    try:
        text = browser.text(max(left(), 10.0))
    except TimeoutError:
        text = ""  # still busy, so not crashed: a crashed viewer's page is idle
    reading = read_viewer(img, text, **read_kwargs)
    return img, reading, time.monotonic() - t0


# ----------------------------------------------------------------------------- runs


def rotor_colors(model_path: str | os.PathLike[str]) -> dict[str, Any]:
    """Geom name -> rgba of the geoms whose name starts with ``rotor`` and that are opaque
    enough to be seen (alpha >= 0.5) and not grey."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(model_path))
    out = {}
    for g in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        rgba = m.geom_rgba[g].tolist()
        if name.startswith("rotor") and rgba[3] >= 0.5 and np.ptp(rgba[:3]) > 0.3:
            out[name] = rgba
    return out


def reading_kwargs(model_path: str | os.PathLike[str]) -> dict[str, Any]:
    """The colours :func:`read_viewer` looks for, from the recording module and the model."""
    from smcone import recording

    return dict(u_rgb=recording._C_U, limit_rgb=recording._C_U_LIMIT,
                rotor_rgba=rotor_colors(model_path))


BUNDLED_MODEL = Path(__file__).parents[1] / "models" / "quadrotor_pitch.xml"


def screenshot_run(run_dir: Path, out_png: Path | None, *, binary: str, timeout: float,
                   window: tuple[int, int] = WINDOW, model_path: Path = BUNDLED_MODEL,
                   ) -> tuple[np.ndarray, ViewerReading, float]:
    """Serve ``run_dir/run.rrd`` on 127.0.0.1, open it with WebGL, screenshot when loaded."""
    from PIL import Image

    from smcone import recording

    with recording.serve_web(run_dir, renderer="webgl") as server, \
            Chromium(binary, server.url, window=window) as browser:
        img, reading, waited = wait_for_viewer(browser, timeout=timeout,
                                               **reading_kwargs(model_path))
    if out_png is not None:
        out_png.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(img).save(out_png, optimize=True)
    return img, reading, waited


_CLI = "import sys; from smcone.cli import main; sys.exit(main())"


def _docs(argv: list[str]) -> int:
    """Regenerate ``docs/img/viewer_*.png`` from fresh runs of the bundled scenario."""
    repo = Path(__file__).parents[1]
    binary = find_chromium()
    if binary is None:
        print("no Chromium found (apt-get install chromium, or set SMCONE_CHROMIUM)",
              file=sys.stderr)
        return 2
    shots = [("viewer_main.png", ["quadrotor_mujoco"]),
             ("viewer_short.png", ["quadrotor_mujoco", "--set", "t_final=2"])]
    with tempfile.TemporaryDirectory() as tmp:
        for png, args in shots:
            run_dir = Path(tmp) / png.removesuffix(".png")
            subprocess.run([sys.executable, "-c", _CLI, "run", *args, "--out", str(run_dir),
                            "--no-figures"], check=True, stdout=subprocess.DEVNULL)
            _, reading, waited = screenshot_run(run_dir, repo / "docs" / "img" / png,
                                                binary=binary, timeout=default_wait(300.0))
            print(f"docs/img/{png}: {reading} after {waited:.0f} s")
    return 0


if __name__ == "__main__":
    if sys.argv[1:2] == ["docs"]:
        sys.exit(_docs(sys.argv[2:]))
    print("usage: python tests/browser.py docs", file=sys.stderr)
    sys.exit(2)
