"""Tests for :mod:`smcone.recording`: read the .rrd back with rerun's own reader."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
import rerun.blueprint as rrb

from smcone import recording, viewer
from smcone.result import SimResult, Status, TriggerLog

QUAD_XML = r"""
<mujoco model="quad_pitch_test">
  <option timestep="0.001" gravity="0 0 -9.81"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <geom name="floor" type="plane" size="3 3 0.1" rgba="0.8 0.8 0.8 1"/>
    <body name="quad" pos="0 0 1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.01 0.01 0.02"/>
      <geom name="frame" type="box" size="0.2 0.05 0.01" rgba="0.2 0.2 0.8 1"/>
      <geom name="rotor_front" type="cylinder" pos="0.2 0 0.02" size="0.06 0.005"/>
      <geom name="rotor_rear" type="cylinder" pos="-0.2 0 0.02" size="0.06 0.005"/>
      <geom name="hub" type="ellipsoid" size="0.04 0.03 0.02"/>
      <geom name="mast" type="capsule" fromto="0 0 0 0 0 0.08" size="0.01"/>
      <site name="front" pos="0.2 0 0"/>
      <site name="rear" pos="-0.2 0 0"/>
    </body>
  </worldbody>
</mujoco>
"""

def _rerun_cli() -> Path:
    """The rerun CLI of the imported rerun-sdk (its ``rerun_cli`` package), else the one
    next to the interpreter: a side-installed newer SDK must compare with its own CLI."""
    try:
        import rerun_cli
    except ImportError:
        return Path(sys.executable).parent / "rerun"
    own = Path(rerun_cli.__file__).parent / "rerun"
    return own if own.is_file() else Path(sys.executable).parent / "rerun"


RERUN_CLI = _rerun_cli()

STATE_NAMES = ("position", "velocity", "pitch", "pitch_rate", "actuator")


class _Surfaces:
    """Stub with the one method :meth:`SimResult.from_run` needs."""

    def __init__(self, n: int):
        rng = np.random.default_rng(0)
        self.c = np.r_[1.0, rng.uniform(0.5, 1.5, n - 1)]
        self.c_hat = self.c + rng.uniform(-0.3, 0.3, n)
        self.c_check = self.c - rng.uniform(-0.3, 0.3, n)

    def values(self, x):
        return x @ self.c, x @ self.c_hat, x @ self.c_check


def make_result(t_final: float = 2.0, dt: float = 1e-3, *, simulator: str = "linear",
                n_triggers: int = 40, model_path: str | None = None, seed: int = 1) -> SimResult:
    """A synthetic run: decaying oscillations and irregular on-grid triggers."""
    n = int(round(t_final / dt)) + 1
    t = np.arange(n) * dt
    k = np.arange(1, 6)
    x = np.exp(-0.3 * t)[:, None] * np.sin(np.outer(t, k) + k)
    rng = np.random.default_rng(seed)
    idx = np.unique(np.r_[0, rng.choice(np.arange(1, n), size=min(n_triggers, n - 1),
                                        replace=False)])
    log = TriggerLog()
    rules = ["cone", "band", "cone+band"]
    for j, i in enumerate(idx):
        rule = "initial" if j == 0 else rules[j % 3]
        bound = np.nan if j % 7 == 3 else 0.002 + 1e-4 * j
        log.append(t[i], rule, "reach" if j % 2 else "slide", bound, bound * 0.9, j % 11 == 5)
    u = np.zeros(n)
    for a, b in zip(idx, np.r_[idx[1:], n], strict=True):
        u[a:b] = -np.sum(x[a])
    extras = {}
    if simulator == "mujoco":
        extras = {"qpos": np.c_[0.3 * x[:, 0], 0.1 * x[:, 1], 0.2 * x[:, 2]],
                  "model_path": model_path}
    return SimResult.from_run(
        t=t, x=x, u=u, d=0.1 * np.sin(3 * t), surfaces=_Surfaces(5), log=log,
        status=Status.COMPLETE, status_time=t[-1], simulator=simulator, strategy="cone",
        dt=dt, delta=0.05, state_names=STATE_NAMES, extras=extras)


def read_rrd(path: Path) -> dict[str, pa.Table]:
    """Entity path -> table of all its rows (chunks concatenated, sorted by sim_time)."""
    parts: dict[str, list[pa.RecordBatch]] = defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).stream():
        batch = chunk.to_record_batch()
        batch = batch.drop_columns([c for c in batch.schema.names
                                    if c.startswith("rerun.controls")])
        parts[chunk.entity_path].append(batch)
    out = {}
    for entity, batches in parts.items():
        tables = [pa.Table.from_batches([b]) for b in batches]
        table = pa.concat_tables(tables, promote_options="default")
        # Chunks of one entity (static styling, data) arrive in either order: fix the
        # column order so tables compare by content.
        table = table.select(sorted(table.column_names))
        if recording.TIMELINE in table.column_names:
            table = table.sort_by(recording.TIMELINE)
        out[entity] = table
    return out


def _ns(table: pa.Table) -> np.ndarray:
    return table.column(recording.TIMELINE).cast(pa.int64()).to_numpy()


def _scalars(table: pa.Table) -> np.ndarray:
    return np.array([v[0] for v in table.column("Scalars:scalars").to_pylist()])


def _timed(table: pa.Table) -> pa.Table:
    """Rows that are on the timeline (drop static styling rows)."""
    col = table.column(recording.TIMELINE)
    return table.filter(pa.compute.is_valid(col))


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("model") / "quad.xml"
    p.write_text(QUAD_XML)
    return p


@pytest.fixture(scope="module")
def linear_rrd(tmp_path_factory):
    res = make_result()
    out = recording.write_recording(res, tmp_path_factory.mktemp("run"),
                                    scenario={"name": "synthetic", "k": [1, 2]},
                                    summary={"n_triggers": res.n_triggers})
    return res, out


@pytest.fixture(scope="module")
def mujoco_rrd(tmp_path_factory, model_file):
    res = make_result(simulator="mujoco", model_path=str(model_file))
    out = recording.write_recording(res, tmp_path_factory.mktemp("run") / "q.rrd",
                                    scenario={"name": "quad"})
    return res, out


EXPECTED = ([f"/states/{n}" for n in STATE_NAMES]
            + ["/input/u", "/input/d", "/input/u_at_trigger", "/sliding/s", "/sliding/s_hat",
               "/sliding/s_check", "/sliding/band_upper", "/sliding/band_lower",
               "/sliding/s_at_trigger", "/cone/in_D", "/cone/in_D_star", "/events",
               "/inter_event/time", "/inter_event/bound", "/inter_event/bound_paper",
               "/info/result", "/info/scenario", "/info/summary"])
WORLD = ["/world", "/world/quadrotor", "/world/trajectory", "/world/scene/floor",
         "/world/quadrotor/geoms/frame", "/world/quadrotor/geoms/rotor_front",
         "/world/quadrotor/geoms/rotor_rear", "/world/quadrotor/geoms/hub",
         "/world/quadrotor/geoms/mast"]


class TestFileLayout:
    def test_run_dir_gets_run_rrd_and_no_temp_left(self, linear_rrd):
        _, out = linear_rrd
        assert out.name == "run.rrd" and out.is_file()
        assert [p.name for p in out.parent.iterdir()] == ["run.rrd"]

    def test_expected_entities(self, linear_rrd):
        data = read_rrd(linear_rrd[1])
        missing = [e for e in EXPECTED if e not in data]
        assert not missing
        assert not any(e.startswith("/world") for e in data)

    def test_one_recording_with_deterministic_id_and_a_blueprint(self, linear_rrd):
        res, out = linear_rrd
        reader = rr.chunk.RrdReader(out)
        (store,) = reader.recordings()
        assert store.application_id == "smcone"
        rid = recording.recording_id_for(res, {"name": "synthetic", "k": [1, 2]})
        assert store.recording_id == rid and rid.startswith("synthetic-cone-linear-")
        assert recording.recording_id_for(res, {"name": "synthetic", "k": [1, 3]}) != rid
        assert len(reader.blueprints()) == 1

    def test_no_wall_clock_timelines(self, linear_rrd):
        for chunk in rr.chunk.RrdReader(linear_rrd[1]).stream():
            assert set(chunk.timeline_names) <= {recording.TIMELINE}, chunk.entity_path
            assert "RecordingInfo:start_time" not in chunk.to_record_batch().schema.names


class TestContent:
    def test_states_and_inputs_full_rate(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        t_ns = np.rint(res.t * 1e9).astype(np.int64)
        for j, name in enumerate(STATE_NAMES):
            tab = _timed(data[f"/states/{name}"])
            np.testing.assert_array_equal(_ns(tab), t_ns)
            np.testing.assert_array_equal(_scalars(tab), res.x[:, j])
        for entity, ref in (("/input/u", res.u), ("/input/d", res.d), ("/sliding/s", res.s),
                            ("/sliding/s_hat", res.s_hat), ("/sliding/s_check", res.s_check)):
            np.testing.assert_array_equal(_scalars(_timed(data[entity])), ref)

    def test_trigger_instants_to_the_ns(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        want = np.rint(res.trigger_times * 1e9).astype(np.int64)
        for entity in ("/sliding/s_at_trigger", "/input/u_at_trigger", "/events"):
            np.testing.assert_array_equal(_ns(_timed(data[entity])), want, err_msg=entity)
        idx = np.searchsorted(res.t, res.trigger_times)
        np.testing.assert_array_equal(_scalars(_timed(data["/sliding/s_at_trigger"])), res.s[idx])
        np.testing.assert_array_equal(_scalars(_timed(data["/input/u_at_trigger"])), res.u[idx])

    def test_to_ns_rounds_where_float_seconds_would_truncate(self):
        # Why recording.to_ns exists: rerun 0.41's float conversion floors
        # (1.025 * 1e9 == 1024999999.9999999 in floating point); later releases round.
        t = np.arange(1026) * 1e-3
        assert recording.to_ns(t).astype(np.int64)[1025] == 1_025_000_000
        floored = rr.TimeColumn("t", duration=t).times.cast(pa.int64()).to_pylist()[1025]
        if rr.__version__.startswith("0.41."):
            assert floored == 1_024_999_999

    def test_cone_membership(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        assert res.in_cone.any() and not res.in_cone.all()
        np.testing.assert_array_equal(_scalars(_timed(data["/cone/in_D"])).astype(bool),
                                      res.in_cone)
        np.testing.assert_array_equal(_scalars(_timed(data["/cone/in_D_star"])).astype(bool),
                                      res.in_practical_cone)

    def test_band_inter_event_and_bounds(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        np.testing.assert_array_equal(_scalars(_timed(data["/sliding/band_upper"])), [0.05, 0.05])
        np.testing.assert_array_equal(_scalars(_timed(data["/sliding/band_lower"])), [-0.05, -0.05])
        iet = _timed(data["/inter_event/time"])
        np.testing.assert_array_equal(_ns(iet), np.rint(res.trigger_times[:-1] * 1e9))
        np.testing.assert_array_equal(_scalars(iet), res.inter_event_times)
        ok = np.isfinite(res.trigger_bound)
        assert not ok.all()
        bound = _timed(data["/inter_event/bound"])
        np.testing.assert_array_equal(_ns(bound), np.rint(res.trigger_times[ok] * 1e9))
        np.testing.assert_array_equal(_scalars(bound), res.trigger_bound[ok])

    def test_text_log_names_rule_mode_and_inter_event_time(self, linear_rrd):
        res, out = linear_rrd
        tab = _timed(read_rrd(out)["/events"])
        texts = [v[0] if isinstance(v, list) else v for v in tab.column("TextLog:text").to_pylist()]
        assert len(texts) == len(res.trigger_times)
        for i in (0, 1, len(texts) - 1):
            assert f"rule={res.trigger_rule[i]}" in texts[i]
            assert f"mode={res.trigger_mode[i]}" in texts[i]
        assert f"Δt_prev={res.inter_event_times[0]:.6g} s" in texts[1]

    def test_every_event_line_and_level(self, linear_rrd):
        """Each line in full, written out here per trigger: the synthetic run has triggers
        delayed by the min dwell (WARN) and bounds that are not finite ("—")."""
        res, out = linear_rrd
        tab = _timed(read_rrd(out)["/events"])
        flat = [[v[0] if isinstance(v, list) else v for v in tab.column(c).to_pylist()]
                for c in ("TextLog:text", "TextLog:level")]
        tt, iet = res.trigger_times, np.diff(res.trigger_times)

        def fmt(v: float) -> str:
            return f"{v:.6g} s" if np.isfinite(v) else "—"

        want, levels = [], []
        for i, t in enumerate(tt):
            prev = fmt(iet[i - 1]) if i > 0 else "—"
            nxt = fmt(iet[i]) if i < len(iet) else "—"
            line = (f"#{i} t={t:.6f} s  rule={res.trigger_rule[i]}  mode={res.trigger_mode[i]}"
                    f"  Δt_prev={prev}  Δt_next={nxt}  bound={fmt(res.trigger_bound[i])}")
            dwell = bool(res.trigger_dwell[i])
            want.append(line + ("  (delayed by min dwell)" if dwell else ""))
            levels.append("WARN" if dwell else "INFO")
        assert res.trigger_dwell.any() and not np.isfinite(res.trigger_bound).all()
        assert flat == [want, levels]

    def test_info_documents(self, linear_rrd):
        data = read_rrd(linear_rrd[1])
        text = data["/info/scenario"].column("TextDocument:text").to_pylist()[0]
        text = text[0] if isinstance(text, list) else text
        body = text.split("```json\n", 1)[1].split("\n```", 1)[0]
        assert json.loads(body) == {"name": "synthetic", "k": [1, 2]}

    def test_writing_twice_gives_identical_data(self, tmp_path):
        res = make_result(t_final=0.5)
        a = recording.write_recording(res, tmp_path / "a.rrd", scenario={"name": "x"})
        b = recording.write_recording(res, tmp_path / "b.rrd", scenario={"name": "x"})
        da, db = read_rrd(a), read_rrd(b)
        assert da.keys() == db.keys()
        for entity in da:
            assert da[entity].equals(db[entity]), entity
        (sa,), (sb,) = rr.chunk.RrdReader(a).recordings(), rr.chunk.RrdReader(b).recordings()
        assert sa.recording_id == sb.recording_id
        if RERUN_CLI.is_file():  # rerun's own comparison agrees
            subprocess.run([str(RERUN_CLI), "rrd", "compare", str(a), str(b)], check=True,
                           capture_output=True, timeout=60)

    @pytest.mark.skipif(not RERUN_CLI.is_file(), reason="rerun CLI not next to the interpreter")
    def test_rerun_cli_verifies_file(self, mujoco_rrd):
        proc = subprocess.run([str(RERUN_CLI), "rrd", "verify", str(mujoco_rrd[1])],
                              capture_output=True, text=True, timeout=60)
        assert proc.returncode == 0, proc.stderr

    def test_no_triggers_and_bad_input(self, tmp_path):
        res = make_result(t_final=0.1, n_triggers=0)
        out = recording.write_recording(res, tmp_path / "r.rrd")
        assert len(_timed(read_rrd(out)["/events"])) == 1
        with pytest.raises(ValueError, match="chunk_rows"):
            recording.write_recording(res, tmp_path / "bad.rrd", chunk_rows=0)
        assert not list(tmp_path.glob(".*tmp")) and not (tmp_path / "bad.rrd").exists()

    def test_chunking_does_not_change_data(self, tmp_path):
        res = make_result(t_final=0.3)
        a = read_rrd(recording.write_recording(res, tmp_path / "a.rrd"))
        b = read_rrd(recording.write_recording(res, tmp_path / "b.rrd", chunk_rows=37))
        for entity in a:
            assert a[entity].equals(b[entity]), entity


class TestMujoco:
    def test_world_entities(self, mujoco_rrd):
        data = read_rrd(mujoco_rrd[1])
        missing = [e for e in EXPECTED + WORLD if e not in data]
        assert not missing

    def test_pose_decimated_and_matches_qpos(self, mujoco_rrd):
        res, out = mujoco_rrd
        tab = _timed(read_rrd(out)["/world/quadrotor"])
        t_ns = _ns(tab)
        assert len(t_ns) == 201  # 2 s at 100 Hz, plus t = 0
        assert t_ns[0] == 0 and t_ns[-1] == np.rint(res.t[-1] * 1e9)
        k = np.rint(t_ns / 1e6).astype(int)  # dt = 1 ms
        tr = np.array([v[0] for v in tab.column("Transform3D:translation").to_pylist()])
        q = np.array([v[0] for v in tab.column("Transform3D:quaternion").to_pylist()])
        qpos = res.extras["qpos"][k]
        np.testing.assert_allclose(tr, np.c_[qpos[:, 0], np.zeros(len(k)), 1.0 + qpos[:, 1]],
                                   atol=1e-12)
        # Hinge about +y: quaternion (x, y, z, w) = (0, sin(θ/2), 0, cos(θ/2)).
        th = qpos[:, 2]
        np.testing.assert_allclose(q, np.c_[0 * th, np.sin(th / 2), 0 * th, np.cos(th / 2)],
                                   atol=1e-7)

    def test_static_geometry(self, mujoco_rrd):
        data = read_rrd(mujoco_rrd[1])
        box = data["/world/quadrotor/geoms/frame"]
        assert box.column("Boxes3D:half_sizes").to_pylist()[0] == [pytest.approx([0.2, 0.05, 0.01])]
        cyl = data["/world/quadrotor/geoms/rotor_front"]
        assert "Cylinders3D:lengths" in cyl.column_names
        c = cyl.column("Cylinders3D:centers").to_pylist()[0][0]
        assert c == pytest.approx([0.2, 0.0, 0.02])
        assert "Ellipsoids3D:half_sizes" in data["/world/quadrotor/geoms/hub"].column_names
        assert "Capsules3D:lengths" in data["/world/quadrotor/geoms/mast"].column_names

    def test_bundled_model_draws_every_geom(self, tmp_path):
        model = Path(__file__).parents[1] / "models" / "quadrotor_pitch.xml"
        if not model.is_file():
            pytest.skip("models/quadrotor_pitch.xml not present")
        import mujoco

        m = mujoco.MjModel.from_xml_path(str(model))
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in range(m.ngeom)]
        res = make_result(t_final=0.5, simulator="mujoco", model_path=str(model))
        data = read_rrd(recording.write_recording(res, tmp_path))
        drawn = {e.rsplit("/", 1)[1] for e in data if e.startswith(("/world/quadrotor/geoms/",
                                                                      "/world/scene/"))}
        assert drawn == set(names)

    def test_missing_model_warns_and_still_writes(self, tmp_path):
        res = make_result(t_final=0.2, simulator="mujoco", model_path=str(tmp_path / "nope.xml"))
        with pytest.warns(RuntimeWarning, match="3D view skipped"):
            out = recording.write_recording(res, tmp_path)
        data = read_rrd(out)
        assert "/sliding/s" in data and "/world/quadrotor" not in data


class TestViewerEntryPoints:
    def test_view_missing_file(self, tmp_path):
        with pytest.raises(FileNotFoundError, match="no recording"):
            recording.view(tmp_path)

    def test_view_command(self, linear_rrd, monkeypatch):
        calls = []

        class FakePopen:
            def __init__(self, cmd):
                calls.append(cmd)

        monkeypatch.setattr(viewer.subprocess, "Popen", FakePopen)
        recording.view(linear_rrd[1].parent)
        assert calls == [[sys.executable, "-m", "rerun", str(linear_rrd[1])]]

    def test_opening_is_the_viewer_modules(self):
        # recording re-exports smcone.viewer's names: one function each, not two.
        for name in ("view", "serve_web", "WebViewer", "rrd_path", "RRD_NAME"):
            assert getattr(recording, name) is getattr(viewer, name), name

    def test_spawn_sends_same_content(self, monkeypatch, tmp_path):
        # No viewer headless: redirect spawn to a file sink and compare with write_recording.
        sink = tmp_path / "spawned.rrd"

        def fake_spawn(self, *, port, memory_limit, default_blueprint):
            self.save(sink, default_blueprint=default_blueprint)

        monkeypatch.setattr(rr.RecordingStream, "spawn", fake_spawn)
        res = make_result(t_final=0.2)
        rid = recording.spawn_recording(res, scenario={"name": "s"})
        ref = recording.write_recording(res, tmp_path / "ref.rrd", scenario={"name": "s"})
        a, b = read_rrd(sink), read_rrd(ref)
        assert rid == recording.recording_id_for(res, {"name": "s"})
        assert a.keys() == b.keys() and all(a[e].equals(b[e]) for e in a)

    def test_spawn_failure_is_runtime_error(self, monkeypatch):
        def boom(self, **kwargs):
            raise OSError("no display")

        monkeypatch.setattr(rr.RecordingStream, "spawn", boom)
        with pytest.raises(RuntimeError, match="could not spawn"):
            recording.spawn_recording(make_result(t_final=0.05))


_LONG_RUN = textwrap.dedent("""
    import json, resource, sys, time
    sys.path.insert(0, {tests!r})
    from test_recording import make_result
    from smcone import recording
    res = make_result(t_final={t_final}, n_triggers=3000)
    def rss_mb():
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * resource.getpagesize() / 2**20
    def hwm_mb():  # this process's own peak RSS (VmHWM: not inherited, unlike ru_maxrss)
        with open("/proc/self/status") as f:
            return next(int(ln.split()[1]) for ln in f if ln.startswith("VmHWM")) / 1024
    before = rss_mb()
    try:  # reset VmHWM to the current RSS: make_result's own peak is not the writer's
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass  # then the peak may include make_result's (an over-estimate, never under)
    t0 = time.perf_counter()
    out = recording.write_recording(res, {out!r})
    dt = time.perf_counter() - t0
    peak = hwm_mb()
    print(json.dumps({{"seconds": dt, "growth_mb": peak - before, "before_mb": before,
                      "size_mb": out.stat().st_size / 2**20}}))
""")


def _run_long(tmp_path: Path, t_final: float) -> dict:
    code = _LONG_RUN.format(tests=str(Path(__file__).parent), t_final=t_final,
                            out=str(tmp_path / "long.rrd"))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
class TestScale:
    def test_200s_at_1khz_bounded_memory(self, tmp_path):
        stats = _run_long(tmp_path, 200.0)
        print(f"\n200 s x 1 kHz: {stats}")
        assert stats["growth_mb"] < 500
        # The big arrays alone are ~30 MB; a sane file is well under 100 MB.
        assert stats["size_mb"] < 100
        tab = _timed(read_rrd(tmp_path / "long.rrd")["/states/position"])
        assert len(tab) == 200_001

    def test_memory_measure_is_the_writers_own(self, tmp_path):
        # ru_maxrss survives fork + exec: a child of a 700 MB pytest process "peaked" at
        # 700 MB before it ran a line (what failed CI at 541 MB). VmHWM is the child's own.
        ballast = np.ones(int(700e6 / 8))
        stats = _run_long(tmp_path, 2.0)
        assert ballast.sum() > 0  # alive (and resident) while the child runs
        assert stats["growth_mb"] < 100, stats

    def test_20s_time_share(self, tmp_path):
        res = make_result(t_final=20.0, n_triggers=500)
        t0 = time.perf_counter()
        out = recording.write_recording(res, tmp_path)
        dt = time.perf_counter() - t0
        print(f"\n20 s x 1 kHz write: {dt:.3f} s, {out.stat().st_size / 2**20:.2f} MB")
        assert dt < 5.0


class TestRealLinearSimulator:
    """With the real fixed-step linear simulator, when it is present."""

    def test_triggers_and_cone_round_trip(self, tmp_path):
        sim_linear = pytest.importorskip("smcone.sim_linear")
        from smcone.disturbances import Sinusoid
        from smcone.plant import LinearPlant
        from smcone.strategy import Controller, StrategyParams, build_strategy
        from smcone.surfaces import design_surfaces

        plant = LinearPlant(A=[[0.0, 1.0], [-1.0, 0.5]], B=[0.0, 1.0], d_max=0.3)
        surf = design_surfaces(plant, [-2.0])
        params = StrategyParams(n=2, sigma=0.3, beta=0.05, nu=0.5, k0=3.0, k1=1.0, K=3.0,
                                delta=0.05)
        ctrl = Controller(build_strategy("theorem1", plant, surf, params))
        res = sim_linear.simulate(plant, ctrl, Sinusoid(0.2, 2.0), np.array([1.0, 0.0]),
                                  t_final=2.0, dt=1e-3)
        assert res.n_triggers > 5
        data = read_rrd(recording.write_recording(res, tmp_path, scenario={"name": "lin"}))
        assert {"/states/x1", "/states/x2"} <= data.keys()
        want = np.rint(res.trigger_times * 1e9).astype(np.int64)
        np.testing.assert_array_equal(_ns(_timed(data["/sliding/s_at_trigger"])), want)
        np.testing.assert_array_equal(_scalars(_timed(data["/cone/in_D"])).astype(bool),
                                      res.in_cone)
        np.testing.assert_array_equal(_scalars(_timed(data["/cone/in_D_star"])).astype(bool),
                                      res.in_practical_cone)
        texts = _timed(data["/events"]).column("TextLog:text").to_pylist()
        assert all(f"rule={r}" in (t[0] if isinstance(t, list) else t)
                   for t, r in zip(texts, res.trigger_rule, strict=True))


X_QUAD_XML = r"""
<mujoco model="x_quad_test">
  <option timestep="0.001"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="core" pos="0 0 1">
      <freejoint/>
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.01 0.01 0.02"/>
      <geom name="body" type="box" size="0.1 0.1 0.02"/>
      <site name="r1" pos="0.2 0.2 0"/>
      <site name="r2" pos="-0.2 0.2 0"/>
      <site name="r3" pos="-0.2 -0.2 0"/>
      <site name="r4" pos="0.2 -0.2 0" euler="0.3 0 0"/>
    </body>
  </worldbody>
  <actuator>
    <general name="m1" site="r1" gear="0 0 1 0 0 0.01"
             dyntype="filterexact" dynprm="0.03" gainprm="5"/>
    <general name="m2" site="r2" gear="0 0 1 0 0 -0.01"
             dyntype="filterexact" dynprm="0.03" gainprm="5"/>
    <general name="m3" site="r3" gear="0 0 1 0 0 0.01"
             dyntype="filterexact" dynprm="0.03" gainprm="5"/>
    <general name="m4" site="r4" gear="0 0 1 0 0 -0.01"
             dyntype="filterexact" dynprm="0.03" gainprm="5"/>
  </actuator>
</mujoco>
"""

CHATTERING = ["/input/u", "/input/d", "/states/actuator", "/states/pitch_rate", "/sliding/s",
              "/sliding/s_hat", "/sliding/s_check"]


def _static(table: pa.Table, column: str):
    col = table.column(recording.TIMELINE) if recording.TIMELINE in table.column_names else None
    rows = table if col is None else table.filter(pa.compute.is_null(col))
    vals = [v for v in rows.column(column).to_pylist() if v is not None]
    assert len(vals) == 1, column
    return vals[0]


class TestViewerLayout:
    """What the viewer is told to show (issue 15): envelopes, trigger lanes, legends, camera."""

    def test_every_line_keeps_its_min_max_envelope(self, mujoco_rrd):
        data = read_rrd(mujoco_rrd[1])
        minmax = int(rr.components.AggregationPolicy.MinMax.value)
        lines = [e for e, tab in data.items()
                 if "SeriesLines:aggregation_policy" in tab.column_names]
        assert set(CHATTERING) <= set(lines)
        for entity in lines:
            assert _static(data[entity], "SeriesLines:aggregation_policy") == [minmax], entity

    def test_schema_version_property(self, linear_rrd):
        tab = read_rrd(linear_rrd[1])[f"/__properties/{recording.SCHEMA_PROPERTY}"]
        row = {k: tab.column(k).to_pylist()[0] for k in tab.column_names}
        assert row["schema_version"] == [recording.SCHEMA_VERSION] == [3]
        assert row["rerun_sdk_version"] == [rr.__version__]
        assert "smcone_version" in row

    def test_trigger_lanes_one_per_rule_at_the_trigger_instants(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        rules = list(dict.fromkeys(res.trigger_rule.tolist()))
        assert rules == ["initial", "band", "cone+band", "cone"]
        seen = []
        for j, rule in enumerate(rules):
            tab = _timed(data[f"/triggers/{recording._slug(rule)}"])
            want = np.rint(res.trigger_times[res.trigger_rule == rule] * 1e9).astype(np.int64)
            np.testing.assert_array_equal(_ns(tab), want)
            np.testing.assert_array_equal(_scalars(tab), len(rules) - j)
            assert _static(data[f"/triggers/{recording._slug(rule)}"],
                           "SeriesPoints:names") == [rule]
            seen.extend(want)
        assert sorted(seen) == sorted(np.rint(res.trigger_times * 1e9).astype(np.int64))

    def test_u_limit_lines(self, linear_rrd):
        res, out = linear_rrd
        data = read_rrd(out)
        umax = np.max(np.abs(res.u))
        assert umax > 0
        np.testing.assert_array_equal(_scalars(_timed(data["/input/u_max"])), [umax, umax])
        np.testing.assert_array_equal(_scalars(_timed(data["/input/u_min"])), [-umax, -umax])
        np.testing.assert_array_equal(_ns(_timed(data["/input/u_max"])),
                                      np.rint(res.t[[0, -1]] * 1e9))

    def test_blueprint_legends_above_the_data_and_markers_off_the_curves(self):
        res = make_result()
        bp = recording.build_blueprint(res, world=True)
        left, middle, right = bp.root_container.contents
        views = {v.name: v for v in middle.contents}
        sliding, inputs = views["Sliding variables"], views["Input"]
        assert "- /sliding/s_at_trigger" in sliding.contents
        assert "- /input/u_at_trigger" in inputs.contents
        lanes = [v for n, v in views.items() if n.startswith("Trigger instants")]
        assert len(lanes) == 1 and lanes[0].origin == "/triggers"
        assert "initial, band, cone+band, cone" in lanes[0].name
        for view, arrays, n in ((sliding, [res.s, res.s_hat, res.s_check], 5),
                                (inputs, [res.u, res.d], 4)):
            (lo, hi), = view.properties["ScalarAxis"].range.as_arrow_array().to_pylist()
            dlo = min(float(np.min(a)) for a in arrays)
            dhi = max(float(np.max(a)) for a in arrays)
            assert lo < dlo and dhi < hi
            # the strip above the data, where the legend sits, is >= the legend's share
            assert (hi - dhi) / (hi - lo) >= recording._legend_strip(n) - 1e-9
            legend = view.properties["PlotLegend"]
            assert legend.corner.as_arrow_array().to_pylist() == [
                int(rrb.Corner2D.RightTop.value)]
        for view in right.contents:  # one series each: no legend
            assert view.properties["PlotLegend"].visible.as_arrow_array().to_pylist() == [False]
        (world,) = [v for v in left.contents if getattr(v, "name", None) == "Quadrotor"]
        assert world.origin == "/world/follow" and "+ /world/**" in world.contents

    def test_y_axis_copes_with_diverged_data(self):
        assert recording._y_axis([[np.nan, np.inf]], 2) is None
        assert recording._y_axis([[-1e308, 1e308]], 2) is None
        axis = recording._y_axis([[3.0, 3.0]], 0)
        (lo, hi), = axis.range.as_arrow_array().to_pylist()
        assert lo < 3.0 < hi

    def test_follow_frame_is_the_body_position_without_rotation(self, mujoco_rrd):
        data = read_rrd(mujoco_rrd[1])
        body, follow = _timed(data["/world/quadrotor"]), _timed(data["/world/follow"])
        np.testing.assert_array_equal(_ns(body), _ns(follow))
        assert body.column("Transform3D:translation").to_pylist() == \
            follow.column("Transform3D:translation").to_pylist()
        assert "Transform3D:quaternion" not in follow.column_names

    def test_thrust_arrows_generic_over_rotor_sites(self, tmp_path):
        import mujoco

        model = tmp_path / "x.xml"
        model.write_text(X_QUAD_XML)
        m = mujoco.MjModel.from_xml_string(X_QUAD_XML)
        res = make_result(t_final=0.5, simulator="mujoco", model_path=str(model))
        n = len(res.t)
        rng = np.random.default_rng(3)
        act = rng.uniform(-0.5, 2.0, (n, 4))
        qpos = np.tile(np.r_[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
        qpos[:, 0] = np.linspace(0, 5, n)  # it flies off: the follow frame goes with it
        res.extras.update(qpos=qpos, qvel=np.zeros((n, 6)), act=act)
        data = read_rrd(recording.write_recording(res, tmp_path))
        arrows = data["/world/quadrotor/thrust"]
        origins = _static(arrows, "Arrows3D:origins")
        np.testing.assert_allclose(origins, m.site_pos, atol=1e-12)
        tab = _timed(arrows)
        k = np.rint(_ns(tab) / 1e6).astype(int)
        vec = np.array(tab.column("Arrows3D:vectors").to_pylist())
        assert vec.shape == (len(k), 4, 3)
        axes = np.array([m.site_quat[i] for i in range(4)])
        z = np.zeros((4, 3))
        for i in range(4):
            mujoco.mju_rotVecQuat(z[i], np.array([0.0, 0.0, 1.0]), axes[i])
        thrust = 5.0 * act[k]
        scale = recording._THRUST_ARROW_M / np.max(np.abs(thrust))
        np.testing.assert_allclose(vec, (thrust * scale)[:, :, None] * z[None], atol=1e-6)
        follow = np.array([v[0] for v in _timed(data["/world/follow"])
                           .column("Transform3D:translation").to_pylist()])
        np.testing.assert_allclose(follow[:, 0], qpos[k, 0], atol=1e-12)

    def test_thrust_of_a_general_actuator_is_mujocos_force(self, tmp_path):
        # An affine bias takes the mj_forward path: arrows follow MuJoCo's actuator_force.
        import mujoco

        xml = X_QUAD_XML.replace('gainprm="5"/>', 'gainprm="5" biastype="affine" '
                                 'biasprm="0.5 0 0"/>')
        model = tmp_path / "xa.xml"
        model.write_text(xml)
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        res = make_result(t_final=0.2, simulator="mujoco", model_path=str(model))
        n = len(res.t)
        act = np.random.default_rng(4).uniform(0.0, 2.0, (n, 4))
        qpos = np.tile(np.r_[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0], (n, 1))
        res.extras.update(qpos=qpos, qvel=np.zeros((n, 6)), act=act)
        tab = _timed(read_rrd(recording.write_recording(res, tmp_path))["/world/quadrotor/thrust"])
        k = np.rint(_ns(tab) / 1e6).astype(int)
        vec = np.array(tab.column("Arrows3D:vectors").to_pylist())
        ref = np.empty((len(k), 4))
        for r, i in enumerate(k):
            d.qpos[:], d.act[:], d.ctrl[:] = qpos[i], act[i], act[i]
            mujoco.mj_forward(m, d)
            ref[r] = d.actuator_force
        np.testing.assert_allclose(ref, 5.0 * act[k] + 0.5, rtol=1e-12)
        scale = recording._THRUST_ARROW_M / np.max(np.abs(ref))
        np.testing.assert_allclose(np.linalg.norm(vec, axis=2), np.abs(ref) * scale, atol=1e-6)

    def test_no_thrust_arrows_without_activations(self, mujoco_rrd):
        data = read_rrd(mujoco_rrd[1])
        assert "/world/quadrotor/thrust" not in data  # the test model has no actuators


class TestFreeFlyingVehicle:
    """The 6-DOF recording (issue 12): the other axes and rotors as series, and the body
    drawn from the model the run compiled, not from the template file."""

    @pytest.fixture(scope="class")
    @classmethod
    def sixdof(cls, tmp_path_factory):
        from smcone import build, scenario

        sc = scenario.load("quadrotor_6dof", ["t_final=0.3", "plant.l=0.45",
                                              "mujoco.yaw_rate=1", "mujoco.roll0=0.1",
                                              "mujoco.y0=0.2"])
        res, _ = build.run(sc)
        out = recording.write_recording(res, tmp_path_factory.mktemp("six"), scenario={"n": 1})
        return res, read_rrd(out)

    def test_roll_yaw_y_z_and_rotor_thrusts_are_series(self, sixdof):
        res, data = sixdof
        t_ns = recording.to_ns(res.t).astype(np.int64)
        for entity, key in (("/attitude/roll", "roll"), ("/attitude/yaw", "yaw"),
                            ("/position/y", "y"), ("/position/z", "z")):
            tab = _timed(data[entity])
            np.testing.assert_array_equal(_ns(tab), t_ns)
            np.testing.assert_array_equal(_scalars(tab), res.extras[key])
        assert np.ptp(res.extras["yaw"]) > 0.1 and np.abs(res.extras["roll"]).max() > 0.05
        names = res.extras["rotor_names"]
        assert len(names) == 4
        for i, nm in enumerate(names):
            tab = _timed(data[f"/thrust/{nm}"])
            np.testing.assert_array_equal(_scalars(tab), res.extras["rotor_thrust"][:, i])

    def test_blueprint_has_the_vehicle_panels(self, sixdof):
        res, _ = sixdof
        bp = recording.build_blueprint(res)
        cols = bp.root_container.contents
        origins = [str(v.origin) for v in cols[-1].contents]
        assert origins == ["/attitude", "/position", "/thrust"]
        assert len(recording.build_blueprint(make_result()).root_container.contents) == 3
        planar = make_result(simulator="mujoco")
        planar.extras["z"] = np.ones(len(planar.t))  # the planar rig records z too
        assert len(recording.build_blueprint(planar).root_container.contents) == 3

    def test_body_drawn_from_the_model_the_run_compiled(self, sixdof):
        import mujoco

        res, data = sixdof
        ran = mujoco.MjModel.from_xml_string(res.extras["model_xml"])
        template = mujoco.MjModel.from_xml_path(res.extras["model_path"])
        origins = np.asarray(_static(data["/world/quadrotor/thrust"], "Arrows3D:origins"))
        np.testing.assert_allclose(np.hypot(origins[:, 0], origins[:, 1]), 0.45, atol=1e-12)
        np.testing.assert_allclose(origins, ran.site_pos[:4], atol=1e-12)
        assert not np.allclose(origins, template.site_pos[:4])  # the template's arm is 0.3 m
        info = _static(data["/info/result"], "TextDocument:text")[0]
        assert "drawn from the model the run compiled" in info

    def test_xml_that_does_not_compile_falls_back_to_the_file(self, tmp_path, model_file):
        res = make_result(t_final=0.1, simulator="mujoco", model_path=str(model_file))
        res.extras["model_xml"] = "<mujoco><worldbody><body><geom mesh='gone'/></body>" \
                                  "</worldbody></mujoco>"
        data = read_rrd(recording.write_recording(res, tmp_path))
        assert "/world/quadrotor/geoms/frame" in data
        assert "does not compile on its own" in _static(data["/info/result"],
                                                        "TextDocument:text")[0]
