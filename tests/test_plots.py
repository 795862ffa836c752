"""Tests of :mod:`smcone.plots` on synthetic results (fast, headless)."""

from __future__ import annotations

import io
import math
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from matplotlib.figure import Figure

from smcone import plots
from smcone.plant import LinearPlant
from smcone.result import SimResult, Status, TriggerLog
from smcone.surfaces import SlidingSurfaces

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
QUAD_NAMES = ("position", "velocity", "pitch", "pitch_rate", "actuator")


# -- synthetic runs ---------------------------------------------------------------------
def example2_surfaces() -> SlidingSurfaces:
    plant = LinearPlant([[0, 1], [0.1 * 9.8 * 0.3 / 0.15, 0]], [0, 0.3 / 0.15], d_max=0.1)
    return SlidingSurfaces(plant, [2.1, 1], [1.32, 1], [4.1, 1])


def example1_surfaces() -> SlidingSurfaces:
    plant = LinearPlant([[0, 1, 0], [0, 2.1, 4], [-1, 2, 3]], [0, 0, 1], d_max=0.1)
    return SlidingSurfaces(plant, [3.6, 2, 1], [1.23, 1.2, 1], [7.4, 0.9, 1])


def quadrotor_surfaces() -> SlidingSurfaces:
    A = [[0, 1, 0, 0, 0], [0, 0, 9.8, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 80],
         [0, 0, 0, 0, -35]]
    plant = LinearPlant(A, [0, 0, 0, 0, 35], d_max=0.5)
    return SlidingSurfaces(plant, [0.08, 0.37, 1.89, 1.83, 1], [0.14, 0.3, 3, 0.84, 1],
                           [0.08, 0.97, 2.01, 0.79, 1], check_hurwitz=False)


def make_result(surfaces, x0, *, t_final=5.0, dt=1e-2, every=7, n_triggers=None,
                status=Status.COMPLETE, stop_at=None, rate=1.5, bounds="finite",
                rules=("direction", "size_rel"), delta=0.05, dwell_every=0,
                strategy="theorem1", state_names=None, blow_up=False) -> SimResult:
    """A decaying (or, with ``blow_up``, diverging) oscillation sampled every ``dt``.

    Triggers fall on every ``every``-th sample (or the first ``n_triggers`` of those).
    ``bounds``: "finite", "nan" (all NaN), "mixed" (every third NaN) or "high" (above
    every interval, so every point is below the bound).
    """
    x0 = np.asarray(x0, dtype=float)
    n = x0.size
    t = np.arange(0.0, t_final + dt / 2, dt)
    if stop_at is not None:
        t = t[t <= stop_at + 1e-12]
    growth = rate if blow_up else -rate
    phase = np.arange(n)[None, :]
    x = x0[None, :] * np.exp(growth * t[:, None]) * np.cos(3.0 * t[:, None] + phase)
    if blow_up:
        x[-1] = np.inf
        x[-2, 0] = np.nan
    u = -np.sum(x, axis=1)
    d = 0.1 * np.sin(10 * t)
    log = TriggerLog()
    idx = np.arange(0, len(t), every)
    if n_triggers is not None:
        idx = idx[:n_triggers]
    for j, k in enumerate(idx):
        rule = "initial" if j == 0 else rules[j % len(rules)]
        b = 0.5 * every * dt * (1 + 0.3 * math.sin(j))
        if bounds == "nan" or (bounds == "mixed" and j % 3 == 0):
            b = math.nan
        elif bounds == "high":
            b = 3 * every * dt
        bp = 0.6 * b if j % 2 else math.nan
        log.append(t[k], rule, "law7", b, bp, bool(dwell_every and j and j % dwell_every == 0))
    names = state_names or tuple(f"x{i + 1}" for i in range(n))
    with np.errstate(invalid="ignore"):  # inf - inf in s = c^T x of a diverged run
        return SimResult.from_run(t=t, x=x, u=u, d=d, surfaces=surfaces, log=log,
                                  status=status, status_time=float(t[-1]),
                                  simulator="synthetic", strategy=strategy, dt=dt,
                                  delta=delta, state_names=names)


@pytest.fixture(scope="module")
def surf2():
    return example2_surfaces()


@pytest.fixture(scope="module")
def surf3():
    return example1_surfaces()


@pytest.fixture(scope="module")
def ex2(surf2):
    return make_result(surf2, [math.pi / 3, 6.7], state_names=("angle", "angular speed"))


@pytest.fixture(scope="module")
def ex1(surf3):
    # Example 1 starts at |x0| ~ 290 and converges: spans many decades.
    return make_result(surf3, [160, 190, -150], t_final=10.0, rate=2.0)


def _png_ok(path) -> bool:
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == PNG_MAGIC


def _render(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=40)
    return buf.getvalue()


ALL_ONE_RUN = (plots.plot_states, plots.plot_sliding, plots.plot_inter_event)


# -- files ------------------------------------------------------------------------------
@pytest.mark.slow
class TestSaveFigures:
    def test_writes_three_pngs_for_n3(self, ex1, tmp_path):
        out = tmp_path / "run" / "figs"
        paths = plots.save_figures(ex1, out)
        assert [p.name for p in paths] == ["states.png", "sliding.png", "inter_event.png"]
        assert all(_png_ok(p) for p in paths)
        assert sorted(q.name for q in out.iterdir()) == sorted(p.name for p in paths)

    def test_phase_plane_for_n2(self, ex2, surf2, tmp_path):
        paths = plots.save_figures(ex2, tmp_path, surfaces=surf2)
        assert [p.name for p in paths][-1] == "phase_plane.png"
        assert len(paths) == 4 and all(_png_ok(p) for p in paths)

    def test_no_phase_plane_without_surfaces(self, ex2, tmp_path):
        paths = plots.save_figures(ex2, tmp_path)
        assert "phase_plane.png" not in [p.name for p in paths]

    def test_dpi(self, ex2, surf2, tmp_path):
        paths = plots.save_figures(ex2, tmp_path, surfaces=surf2)
        fig = plots.plot_states(ex2)
        w, h = fig.get_size_inches()
        data = paths[0].read_bytes()
        width = int.from_bytes(data[16:20], "big")
        assert abs(width - w * plots.DPI) <= 2

    def test_overwrite_and_failed_write_keeps_old_file(self, ex2, tmp_path, monkeypatch):
        plots.save_figures(ex2, tmp_path)
        before = (tmp_path / "states.png").read_bytes()

        def boom(self, *args, **kwargs):
            raise RuntimeError("disk full")

        monkeypatch.setattr(Figure, "savefig", boom)
        with pytest.raises(RuntimeError, match="disk full"):
            plots.save_figures(ex2, tmp_path)
        assert (tmp_path / "states.png").read_bytes() == before
        assert sorted(q.name for q in tmp_path.iterdir()) == [
            "inter_event.png", "sliding.png", "states.png"]


# -- edge cases -------------------------------------------------------------------------
EDGE_CASES = {
    "zero_triggers": dict(n_triggers=0),
    "one_trigger": dict(n_triggers=1),
    "nan_bounds_no_band": dict(bounds="nan", delta=0.0),
    "mixed_nan_bounds": dict(bounds="mixed"),
    "below_bound": dict(bounds="high"),
    "dwell_combined_rules": dict(dwell_every=4, rules=("direction+size_rel", "mystery")),
    "many_triggers": dict(every=1, t_final=6.0),
    "diverged": dict(status=Status.DIVERGED, blow_up=True, stop_at=3.0, rate=6.0),
    "zeno": dict(status=Status.ZENO, stop_at=1.0, every=1),
    "single_sample": dict(stop_at=0.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(EDGE_CASES))
def test_edge_cases_do_not_crash(case, surf3):
    r = make_result(surf3, [160, 190, -150], **EDGE_CASES[case])
    for make in ALL_ONE_RUN:
        fig = make(r)
        assert isinstance(fig, Figure)
        assert _render(fig)[:8] == PNG_MAGIC


@pytest.mark.parametrize("case", list(EDGE_CASES))
def test_phase_plane_edge_cases(case, surf2):
    r = make_result(surf2, [1.0, 6.7], **EDGE_CASES[case])
    assert _render(plots.plot_phase_plane(r, surf2))[:8] == PNG_MAGIC


@pytest.mark.slow
def test_edge_case_files(surf2, tmp_path):
    r = make_result(surf2, [1.0, 6.7], status=Status.DIVERGED, blow_up=True, stop_at=3.0,
                    rate=6.0, n_triggers=1)
    paths = plots.save_figures(r, tmp_path, surfaces=surf2)
    assert len(paths) == 4 and all(_png_ok(p) for p in paths)


@pytest.mark.slow
def test_quadrotor_run_huge_range(tmp_path):
    r = make_result(quadrotor_surfaces(), [159, 133, -13, -105, 102], t_final=20.0,
                    state_names=QUAD_NAMES, strategy="practical_cone", delta=20.0, rate=0.4)
    paths = plots.save_figures(r, tmp_path)
    assert len(paths) == 3 and all(_png_ok(p) for p in paths)
    fig = plots.plot_states(r)
    labels = [ax.get_ylabel().replace("\n", " ") for ax in fig.axes]
    assert labels[:6] == ["position [m]", "velocity [m/s]", "pitch [rad]",
                          "pitch rate [rad/s]", "actuator state", "input $u$"]


# -- content ----------------------------------------------------------------------------
class TestContent:
    def test_title_names_strategy_and_simulator(self, ex1):
        for make in ALL_ONE_RUN:
            title = make(ex1).get_suptitle()
            assert "theorem1" in title and "synthetic" in title
            assert "DIVERGED" not in title

    def test_status_noted_when_not_complete(self, surf3):
        r = make_result(surf3, [1, 2, 3], status=Status.DIVERGED, blow_up=True, stop_at=2.0)
        for make in ALL_ONE_RUN:
            assert "DIVERGED at t = 2 s" in make(r).get_suptitle()

    def test_states_axes_share_time(self, ex1):
        fig = plots.plot_states(ex1)
        # 3 states, u, trigger strip
        assert len(fig.axes) == 5
        assert fig.axes[0].get_xlim() == fig.axes[-1].get_xlim()
        assert fig.axes[-1].get_xlabel() == "time $t$ [s]"
        assert len(plots.plot_states(ex1, rug=False).axes) == 4

    def test_sliding_symlog_for_wide_range(self, ex1, ex2):
        assert plots.plot_sliding(ex1).axes[0].get_yscale() == "symlog"
        assert plots.plot_sliding(ex1, yscale="linear").axes[0].get_yscale() == "linear"
        narrow = make_result(example2_surfaces(), [1.0, 1.0], rate=0.1)
        assert plots.plot_sliding(narrow).axes[0].get_yscale() == "linear"
        with pytest.raises(ValueError, match="yscale"):
            plots.plot_sliding(ex2, yscale="log")

    def test_inter_event_marks_points_below_bound(self, surf3):
        r = make_result(surf3, [1, 2, 3], bounds="high")
        fig = plots.plot_inter_event(r)
        texts = [t.get_text() for t in fig.legends[0].get_texts()]
        assert f"below corrected bound ({r.n_triggers})" in texts
        assert fig.axes[0].get_yscale() == "log"

    def test_inter_event_no_highlight_when_bound_holds(self, ex1):
        texts = [t.get_text() for t in plots.plot_inter_event(ex1).legends[0].get_texts()]
        assert not any("below corrected" in t for t in texts)
        assert "lower bound (corrected)" in texts
        assert any(t.startswith("lower bound (as printed)") for t in texts)

    def test_inter_event_colours_by_rule_that_ended_interval(self, surf3):
        r = make_result(surf3, [1, 2, 3], rules=("direction", "size_rel", "size_abs"))
        ax = plots.plot_inter_event(r).axes[0]
        by_label = {ln.get_label().split(" (")[0]: ln for ln in ax.get_lines()}
        direction = by_label["direction"]
        assert direction.get_color() == plots.RULE_COLORS["direction"]
        ended_by = r.trigger_rule[1:] == "direction"
        assert len(direction.get_xdata()) == int(ended_by.sum())
        np.testing.assert_allclose(direction.get_xdata(), r.trigger_times[:-1][ended_by])

    def test_phase_plane_rejects_other_n(self, ex1, surf3):
        with pytest.raises(ValueError, match="n = 2"):
            plots.plot_phase_plane(ex1, surf3)

    def test_phase_plane_rejects_mismatched_surfaces(self, ex2, surf3):
        with pytest.raises(ValueError, match="2 entries"):
            plots.plot_phase_plane(ex2, surf3)

    def test_phase_plane_shades_cone(self, ex2, surf2):
        fig = plots.plot_phase_plane(ex2, surf2)
        ax = fig.axes[0]
        polys = [p for p in ax.patches if p.get_facecolor()[:3] != (1.0, 1.0, 1.0)]
        assert len(polys) >= 2   # two wedges of D (and the band)
        # every vertex of the yellow wedges lies in D (up to round-off)
        for p in ax.patches[:2]:
            xy = p.get_xy()
            assert np.all(surf2.values(xy)[1] * surf2.values(xy)[2] <= 1e-9)
        assert ax.get_xlabel() == "angle [rad]"
        assert ax.get_ylabel() == "angular speed [rad/s]"

    def test_keyword_only_options(self, ex1):
        with pytest.raises(TypeError):
            plots.plot_states(ex1, False)  # noqa: FBT003
        with pytest.raises(TypeError):
            plots.plot_sliding(ex1, yscal="linear")

    def test_units_override(self, ex1):
        fig = plots.plot_states(ex1, units=["m", "m/s", ""])
        assert [ax.get_ylabel() for ax in fig.axes[:3]] == ["$x_{1}$ [m]", "$x_{2}$ [m/s]",
                                                            "$x_{3}$"]
        with pytest.raises(ValueError, match="3 entries"):
            plots.plot_states(ex1, units=["m"])


@pytest.mark.parametrize("name, label", [
    ("position", "position [m]"), ("velocity", "velocity [m/s]"), ("pitch", "pitch [rad]"),
    ("pitch_rate", "pitch rate [rad/s]"), ("pitch rate", "pitch rate [rad/s]"),
    ("actuator", "actuator state"), ("x1", "$x_{1}$"), ("z [km]", "z [km]"),
    ("angle", "angle [rad]"), ("angular speed", "angular speed [rad/s]"),
])
def test_state_label(name, label):
    assert plots.state_label(name) == label


# -- comparison -------------------------------------------------------------------------
class TestComparison:
    def test_several_strategies(self, surf3, tmp_path):
        runs = {
            "theorem1": make_result(surf3, [160, 190, -150], strategy="theorem1"),
            "band": make_result(surf3, [160, 190, -150], every=1, strategy="band"),
            "diverged": make_result(surf3, [1, 2, 3], status=Status.DIVERGED, blow_up=True,
                                    stop_at=2.0, strategy="periodic"),
            "silent": make_result(surf3, [1, 2, 3], n_triggers=1, strategy="continuous"),
        }
        fig = plots.plot_comparison(runs)
        assert len(fig.axes) == 3
        assert fig.axes[0].get_yscale() == "log" and fig.axes[2].get_xscale() == "log"
        assert _render(fig)[:8] == PNG_MAGIC

    def test_lines_show_norm_counts_and_cdf(self, surf3):
        """Read back: |x(t)| per run (recomputed here), the cumulative trigger count as a
        post-step through the trigger instants, and the empirical CDF of the intervals."""
        runs = {"a": make_result(surf3, [160, 190, -150], every=7),
                "b": make_result(surf3, [1, 2, 3], every=3, rate=0.5)}
        fig = plots.plot_comparison(runs)
        ax_x, ax_n, ax_d = fig.axes
        for k, r in enumerate(runs.values()):
            norm = ax_x.get_lines()[k]
            np.testing.assert_array_equal(norm.get_xdata(), r.t)
            np.testing.assert_allclose(norm.get_ydata(), np.sqrt((r.x ** 2).sum(axis=1)),
                                       rtol=1e-12)
            tt = np.asarray(r.trigger_times)
            cnt = ax_n.get_lines()[k]
            np.testing.assert_array_equal(cnt.get_xdata()[:-1], tt)
            np.testing.assert_array_equal(cnt.get_ydata()[:-1], np.arange(tt.size))
            cdf = ax_d.get_lines()[k]
            tau = np.sort(np.diff(tt))
            np.testing.assert_allclose(cdf.get_xdata()[1:], tau)
            np.testing.assert_allclose(cdf.get_ydata()[1:], np.arange(1, tau.size + 1) / tau.size)
            assert cdf.get_ydata()[0] == 0.0 and cdf.get_ydata()[-1] == 1.0

    def test_no_intervals_at_all(self, surf3):
        fig = plots.plot_comparison({"a": make_result(surf3, [1, 2, 3], n_triggers=0)})
        assert _render(fig)[:8] == PNG_MAGIC

    def test_empty_raises(self):
        with pytest.raises(ValueError, match="at least one"):
            plots.plot_comparison({})


# -- headless and thread safe -----------------------------------------------------------
def test_does_not_import_pyplot():
    code = ("import sys, smcone.plots; "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.slow
def test_threads(ex1, ex2, surf2, tmp_path):
    jobs = [(ex1, None, tmp_path / "a"), (ex2, surf2, tmp_path / "b")]
    with ThreadPoolExecutor(max_workers=2) as pool:
        outs = list(pool.map(lambda j: plots.save_figures(j[0], j[2], surfaces=j[1]), jobs))
    assert [len(o) for o in outs] == [3, 4]
    assert all(_png_ok(p) for o in outs for p in o)


@pytest.mark.slow
def test_real_linear_run(tmp_path):
    """A real run of Example 2 through save_figures: each figure shows what its caption
    says, read back from the axes of the very figures that were saved. No skip: an API
    change of the simulator is a failure here, not a reason to skip."""
    from smcone import sim_linear as sim
    from smcone.disturbances import Sinusoid
    from smcone.strategy import Controller, StrategyParams, build_strategy

    surf = example2_surfaces()
    params = StrategyParams(n=23, sigma=0.03, beta=0.25, k0=0.95, k1=1.8, K=1.0, nu=0.5,
                            delta=0.05)
    ctl = Controller(build_strategy("practical_cone", surf.plant, surf, params))
    x0 = [math.pi / 3, 6.7]
    r = sim.simulate(surf.plant, ctl, Sinusoid(0.1, 10.0), x0, simulator="fixed",
                     t_final=3.0, dt=1e-3)
    figs: dict[str, Figure] = {}
    paths = plots.save_figures(r, tmp_path, surfaces=surf, keep=figs)
    assert [p.name for p in paths] == ["states.png", "sliding.png", "inter_event.png",
                                       "phase_plane.png"]
    assert all(_png_ok(p) for p in paths)
    assert list(figs) == [p.name for p in paths]
    np.testing.assert_array_equal(r.x[0], x0)  # the run starts where it was told to
    x, t = np.asarray(r.x), np.asarray(r.t)

    # states: one axis per state with x_i(t), then u(t) held between samples
    axes = figs["states.png"].axes
    for i in range(2):
        line = axes[i].get_lines()[0]
        np.testing.assert_array_equal(line.get_xdata(), t)
        np.testing.assert_array_equal(line.get_ydata(), x[:, i])
    lu = axes[2].get_lines()[0]
    assert lu.get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(lu.get_ydata(), r.u)

    # sliding variables: s = c^T x, ŝ, š recomputed here from the states, and ±δ
    ax = figs["sliding.png"].axes[0]
    curves = {ln.get_label(): ln for ln in ax.get_lines() if len(ln.get_xdata()) == len(t)}
    for key, c in (("s", surf.c), ("s_hat", surf.c_hat), ("s_check", surf.c_check)):
        ydata = curves[plots._S_LABEL[key]].get_ydata()
        np.testing.assert_allclose(ydata, x @ np.asarray(c), rtol=1e-12, atol=1e-12)
    levels = sorted(ln.get_ydata()[0] for ln in ax.get_lines() if len(ln.get_xdata()) == 2
                    and ln.get_ydata()[0] == ln.get_ydata()[1] and ln.get_ydata()[0] != 0)
    assert levels == [-0.05, 0.05]

    # inter-event times: the points are (t_i, t_{i+1} - t_i), one series per rule that
    # ended the interval, and the corrected bound is the step line of trigger_bound
    ax = figs["inter_event.png"].axes[0]
    tt = np.asarray(r.trigger_times)
    pts = [ln for ln in ax.get_lines() if ln.get_linestyle() == "None"
           and ln.get_marker() == "o" and ln.get_mfc() != "none"]
    xs = np.concatenate([ln.get_xdata() for ln in pts])
    ys = np.concatenate([ln.get_ydata() for ln in pts])
    order = np.argsort(xs, kind="stable")
    np.testing.assert_array_equal(xs[order], tt[:-1])
    np.testing.assert_allclose(ys[order], np.diff(tt), rtol=1e-12)
    assert sum(len(ln.get_xdata()) for ln in pts) == r.n_triggers
    bound = [ln for ln in ax.get_lines() if ln.get_label() == "lower bound (corrected)"]
    assert len(bound) == 1
    b = np.asarray(r.trigger_bound)[:-1]
    np.testing.assert_allclose(bound[0].get_ydata()[:-1], np.where(b > 0, b, np.nan))

    # phase plane: the trajectory is (x1(t), x2(t)) and the trigger points are x(t_i)
    ax = figs["phase_plane.png"].axes[0]
    by = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_array_equal(by["trajectory"].get_xdata(), x[:, 0])
    np.testing.assert_array_equal(by["trajectory"].get_ydata(), x[:, 1])
    trig = next(ln for lab, ln in by.items() if lab.startswith("trigger points"))
    k = np.rint(tt / r.dt).astype(int)
    np.testing.assert_array_equal(trig.get_xdata(), x[k, 0])
    np.testing.assert_array_equal(trig.get_ydata(), x[k, 1])


# -- what cannot be seen at the PNG's resolution (issue 14) -----------------------------
class TestEnvelope:
    """Long series are drawn as their per-pixel-column envelope: no extreme is dropped."""

    @staticmethod
    def _series(n=60_000, seed=0):
        rng = np.random.default_rng(seed)
        t = np.linspace(0.0, 20.0, n)
        y = np.sin(t) + 0.3 * np.sign(np.sin(400 * t)) + 0.01 * rng.standard_normal(n)
        spikes = rng.choice(n, 25, replace=False)
        y[spikes] += rng.choice([-5.0, 5.0], 25) * rng.uniform(0.5, 2.0, 25)  # 1-sample peaks
        y[1000:1040] = np.nan  # a gap
        y[-1] = np.nan
        return t, y, spikes

    def test_every_extreme_of_every_column_is_kept(self):
        t, y, spikes = self._series()
        cols = 1125
        idx = plots.envelope_indices(t, y, cols)
        assert idx is not None and np.all(np.diff(idx) > 0) and idx.size < t.size / 10
        kept = np.zeros(t.size, bool)
        kept[idx] = True
        assert kept[spikes].all()  # every one-sample peak
        col = np.minimum(((t - t[0]) * (cols / (t[-1] - t[0]))).astype(int), cols - 1)
        for c in np.unique(col):
            sel = np.flatnonzero(col == c)
            fin = sel[np.isfinite(y[sel])]
            assert kept[sel[0]] and kept[sel[-1]]
            if fin.size:
                assert y[idx][col[idx] == c][np.isfinite(y[idx][col[idx] == c])].max() == \
                    y[fin].max()
                assert np.nanmin(y[idx][col[idx] == c]) == y[fin].min()
        # the gap stays a gap: its neighbours and a NaN inside it are kept
        assert kept[999] and kept[1040] and np.isnan(y[idx][(idx >= 1000) & (idx < 1040)]).all()
        assert (idx >= 1000).any() and ((idx >= 1000) & (idx < 1040)).any()
        assert np.isnan(y[idx[-1]])

    def test_short_series_are_drawn_whole(self):
        t = np.linspace(0, 1, 4 * 1125)
        assert plots.envelope_indices(t, np.sin(t), 1125) is None
        assert plots.envelope_indices(t[::-1], t, 10) is None  # not increasing

    def test_long_run_figures_draw_the_envelope(self, surf3):
        r = make_result(surf3, [1.0, 2.0, -1.5], t_final=50.0, dt=1e-3, every=97, rate=0.05)
        r.x[12_345, 1] = 40.0  # one-sample peak
        fig = plots.plot_states(r)
        line = fig.axes[1].get_lines()[0]
        y = np.asarray(line.get_ydata())
        assert len(y) < len(r.t) / 4
        assert y.max() == 40.0 and y.min() == r.x[:, 1].min()
        for ax, full in zip(fig.axes[:3], r.x.T, strict=True):
            yy = ax.get_lines()[0].get_ydata()
            assert yy.max() == full.max() and yy.min() == full.min()
        lu = fig.axes[3].get_lines()[0]
        assert lu.get_drawstyle() == "steps-post"
        assert lu.get_ydata().max() == r.u.max() and lu.get_ydata().min() == r.u.min()
        ax = plots.plot_sliding(r).axes[0]
        s_line = next(ln for ln in ax.get_lines() if ln.get_label() == plots._S_LABEL["s"])
        assert s_line.get_ydata().max() == r.s.max() and s_line.get_ydata().min() == r.s.min()


class TestDrawnOnce:
    def _pixels(self, data: bytes) -> np.ndarray:
        from PIL import Image

        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    @pytest.mark.parametrize("make", ALL_ONE_RUN, ids=lambda f: f.__name__)
    def test_same_picture_as_savefig_drawn_once(self, ex1, make, monkeypatch):
        # Pixel for pixel what savefig (two draws, align_ylabels at every pass) gives.
        plain = io.BytesIO()
        make(ex1).savefig(plain, format="png", dpi=plots.DPI)
        draws = []
        orig = Figure.draw
        monkeypatch.setattr(Figure, "draw", lambda self, r: (draws.append(1), orig(self, r)))
        once = io.BytesIO()
        plots._render_png(make(ex1), once)
        assert len(draws) == 1
        np.testing.assert_array_equal(self._pixels(once.getvalue()),
                                      self._pixels(plain.getvalue()))
