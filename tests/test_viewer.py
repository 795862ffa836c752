"""The recording in the rerun web viewer: ``serve_web``, ``smcone view --web`` and a real
headless Chromium reading the pixels of the default layout (issue 15)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from smcone import cli, recording

sys.path.insert(0, str(Path(__file__).parent))
import browser  # noqa: E402  (tests/browser.py)

CHROMIUM = browser.find_chromium()
NO_CHROMIUM = ("no Chromium on PATH: .ci/run installs Debian's 'chromium' package "
               "(apt-get install -y chromium); set SMCONE_CHROMIUM=/path/to/chromium otherwise")
BROWSER_WAIT_S = browser.default_wait(95.0)
"""Longest wait for the viewer to load in the browser: 95 s on an idle machine (it takes
about a minute on the software rasterizer of 2 cores), scaled up by the load average."""


@pytest.fixture(scope="module")
def short_run(tmp_path_factory) -> Path:
    """A 2 s run of the bundled MuJoCo scenario with its recording (the main job, shortened)."""
    out = tmp_path_factory.mktemp("viewer") / "run"
    assert cli.main(["run", "quadrotor_mujoco", "--set", "t_final=2", "--out", str(out),
                     "--no-figures"]) == 0
    assert (out / "run.rrd").is_file()
    return out


def _listeners(port: int) -> list[str]:
    """Local addresses listening on ``port`` (from /proc/net/tcp*, state LISTEN)."""
    out = []
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(name).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:
                out.append(addr)
    return out



#: the CLI with Python's own Ctrl-C handler: a process started from a shell's background job
#: (or any parent that ignores SIGINT) inherits SIGINT ignored, and Python then keeps it so
_CTRL_C_CLI = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
               "from smcone.cli import main; sys.exit(main())")


class TestServeWeb:
    def test_serves_page_and_recording_on_loopback_only_and_cleans_up(self, short_run):
        with recording.serve_web(short_run, renderer="webgl") as server:
            assert server.url.startswith(f"http://127.0.0.1:{server.web_port}/?url=rerun%2Bhttp")
            assert server.url.endswith("&renderer=webgl")
            assert f"127.0.0.1%3A{server.grpc_port}%2Fproxy" in server.url
            with urllib.request.urlopen(f"http://127.0.0.1:{server.web_port}/", timeout=20) as r:
                assert b"Rerun" in r.read()
            # 127.0.0.1 in /proc/net/tcp is 0100007F; nothing on 0.0.0.0 or ::
            for port in (server.web_port, server.grpc_port):
                assert _listeners(port) == ["0100007F"], port
            proc = server.process
        assert proc.poll() is not None
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)  # the whole group (python -m rerun and the binary) is gone
        assert not server.log_path.exists()

    def test_bad_input(self, tmp_path, short_run):
        with pytest.raises(FileNotFoundError, match="no recording"):
            recording.serve_web(tmp_path)
        with pytest.raises(ValueError, match="renderer"):
            recording.serve_web(short_run, renderer="vulkan")

    def test_cli_view_web_prints_the_url_and_stops_on_ctrl_c(self, short_run):
        proc = subprocess.Popen(
            [sys.executable, "-c", _CTRL_C_CLI,
             "view", str(short_run), "--web", "--renderer", "webgl"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            lines = []
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:
                line = proc.stdout.readline()
                lines.append(line)
                if "http://127.0.0.1:" in line or not line:
                    break
            url = next((ln.strip() for ln in lines if "http://127.0.0.1:" in ln), None)
            assert url is not None, "".join(lines) + proc.stderr.read()
            assert url.endswith("&renderer=webgl")
            with urllib.request.urlopen(url.split("?")[0], timeout=20) as r:
                assert r.status == 200
            proc.send_signal(signal.SIGINT)
            assert proc.wait(30) == 0
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(10)
            proc.stdout.close()
            proc.stderr.close()
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)

    def test_cli_view_web_missing_run_exits_2(self, tmp_path, capsys):
        assert cli.main(["view", str(tmp_path), "--web"]) == 2
        assert "no recording" in capsys.readouterr().err


class TestReading:
    """The pixel reader on synthetic screenshots (so the browser test's asserts can fail)."""

    def _frame(self, *, envelope: bool) -> np.ndarray:
        h, w = 800, 1400
        img = np.full((h, w, 3), 250, np.uint8)
        x0, x1 = int(2 / 7 * w) + 10, int(5 / 7 * w) - 10
        top, bottom = 600, 700
        img[top, x0:x1] = recording._C_U_LIMIT
        img[bottom, x0:x1] = recording._C_U_LIMIT
        mid = (top + bottom) // 2
        for j in range(x0, x1):
            a, b = (top + 5, bottom - 5) if envelope or j % 97 == 0 else (mid - 2, mid + 2)
            img[a:b, j] = recording._C_U
        img[150:170, 100:140] = [217, 51, 51]   # front rotor, opaque
        img[150:170, 200:240] = [51, 102, 217]  # rear rotor
        return img

    def test_envelope_against_averaged_relay(self):
        rotors = {"front": [0.85, 0.2, 0.2, 1.0], "rear": [0.2, 0.4, 0.85, 1.0]}
        kw = dict(u_rgb=recording._C_U, limit_rgb=recording._C_U_LIMIT, rotor_rgba=rotors)
        good = browser.read_viewer(self._frame(envelope=True), "", **kw)
        assert good.loaded and good.u_limit_rows == (600, 700)
        assert good.u_extent > 0.85 and good.u_envelope > 0.99
        assert good.rotor_px == {"front": 800, "rear": 800}
        spiky = browser.read_viewer(self._frame(envelope=False), "", **kw)
        assert spiky.u_extent > 0.85  # sparse spikes reach the limits ...
        assert spiky.u_envelope < 0.05  # ... but the envelope is not drawn along the run
        crashed = browser.read_viewer(self._frame(envelope=True), "Rerun has crashed.", **kw)
        assert crashed.crashed and not crashed.loaded
        gone = self._frame(envelope=True)
        gone[150:170, 100:240] = 250
        assert browser.read_viewer(gone, "", **kw).rotor_px == {"front": 0, "rear": 0}


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason=NO_CHROMIUM)
def test_recording_in_a_real_browser(short_run, tmp_path):
    """Headless Chromium, WebGL, the default layout at the recording's end: no crash, the
    vehicle in the 3D view, the Input panel showing u's envelope (>= 70 % of ±max|u|)."""
    kwargs = browser.reading_kwargs(browser.BUNDLED_MODEL)
    assert set(kwargs["rotor_rgba"]) == {"rotor_front_disc", "rotor_rear_disc"}
    with recording.serve_web(short_run, renderer="webgl") as server, \
            browser.Chromium(CHROMIUM, server.url, window=(1280, 800)) as chrome:
        img, reading, waited = browser.wait_for_viewer(chrome, timeout=BROWSER_WAIT_S,
                                                       **kwargs)
        procs = [server.process, chrome.process]
        leftovers = [chrome.profile, server.log_path]
    from PIL import Image

    Image.fromarray(img).save(tmp_path / "viewer.png")
    msg = f"{reading} after {waited:.0f} s; screenshot {tmp_path / 'viewer.png'}"
    assert not reading.crashed, msg
    assert reading.loaded, msg
    assert min(reading.rotor_px.values()) >= 20, msg
    assert reading.u_extent >= 0.7, msg
    assert reading.u_envelope >= 0.5, msg
    for proc in procs:
        assert proc.poll() is not None
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)
    assert not any(p.exists() for p in leftovers)
