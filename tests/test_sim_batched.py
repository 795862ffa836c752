"""Tests for :mod:`smcone.sim_batched`: each trajectory of a batch against one-at-a-time runs.

Two oracles:

* :func:`smcone.sim_linear.simulate_fixed`, the reference fixed-step simulator, for the
  paper's examples under every strategy (``min_dwell = 0``, no divergence);
* ``py_rollout`` below, a plain-Python loop of ``x_{k+1} = Φ x_k + E_0 u + W_k`` driving
  :meth:`Controller.step <smcone.strategy.Controller.step>` grid point by grid point, for
  divergence, the trigger cap and the minimum dwell. There ``simulate_fixed`` depends on
  how it cuts the run into blocks (it tests a whole block of held-``u`` states for
  divergence before it scans the block for a trigger; with a dwell the rule it names, and
  so a forced mode, depends on whether the postponement crossed a block), so
  grid-point semantics are checked against the grid-point oracle.

States are compared to ``1e-9`` of the trajectory's peak: the simulators evaluate the same
step map, guards and laws, and differ only in how floating-point sums are associated
(``simulate_fixed`` propagates blocks with powers of ``Φ``; the batch steps once per grid
point and takes ``q^T x`` from ``q^T Φ``), which leaves differences of order
``1e-15`` relative. Trigger instants must be identical. Only a guard within rounding of
zero at a grid point could make two runs part; :func:`assert_same_run` allows that, and
compares up to the parting point, only when it finds such a guard.

Every test runs on both paths of the simulator (the module fixture ``batched_path``): the
vectorised numpy loop and the per-trajectory loop of :mod:`smcone.batched_kernels`
(compiled when numba is installed, interpreted otherwise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import smcone.sim_batched as sim_batched
from smcone import kernels, scenario
from smcone.build import setup
from smcone.discretize import StepMap
from smcone.disturbances import Zero
from smcone.result import SimResult, Status
from smcone.sim_batched import BatchResult
from smcone.sim_linear import simulate_fixed
from smcone.strategy import Controller, Mode, Strategy, build_strategy
from smcone.triggers import AnyOf, Sample

T_FINAL = 2.0
N_TRAJ = 8

#: (strategy, parameter overrides) run on every example; the band thresholds are set
#: from the example's x0 (Examples 1 and 2 have no ``nu``)
STRATEGY_CASES = [
    ("theorem1", {}),
    ("theorem3", {"mode_switch": "on_entry"}),
    ("theorem3", {"mode_switch": "at_trigger"}),
    ("practical_cone", {"mode_switch": "on_entry"}),
    ("practical_cone", {"mode_switch": "at_trigger"}),
    ("band", {"band_rule": "size_abs", "nu": "2% of |c^T A x0|"}),
    ("band", {"band_rule": "error_norm", "band_threshold": "1% of |x0|"}),
    ("periodic", {"period": 0.01}),
]
EXAMPLES = ("example1", "example2", "example3")


_path = "auto"


@pytest.fixture(scope="module", params=["vectorised", "per_trajectory"], autouse=True)
def batched_path(request):
    """The path every ``simulate_batched`` call of this module runs."""
    global _path
    _path = request.param
    yield request.param
    _path = "auto"


def simulate_batched(*args, **kwargs) -> BatchResult:
    """``sim_batched.simulate_batched`` on the path of the module fixture."""
    res = sim_batched.simulate_batched(*args, path=_path, **kwargs)
    assert (res.compute_path == "pure") == (_path == "vectorised" or not kernels.ENABLED)
    return res


# -- oracle and helpers --------------------------------------------------------------------
def py_rollout(plant, strategy, disturbance, x0, *, t_final, dt=1e-3, min_dwell=0.0,
               max_triggers=1_000_000, divergence_norm=1e9) -> SimResult:
    """One trajectory, one grid point at a time, through ``Controller.step``."""
    ctrl = Controller(strategy, min_dwell=min_dwell, max_triggers=max_triggers)
    N = int(round(t_final / dt))
    t = np.arange(N + 1) * dt
    smap = StepMap(plant.A, plant.B, dt, block=1)
    W = smap.forcing(smap.coefficients(disturbance, t[:-1]))
    X, U = np.empty((N + 1, plant.n)), np.empty(N + 1)
    X[0] = x0
    u = ctrl.reset(0.0, X[0])
    status, k = Status.COMPLETE, N
    for j in range(N):
        U[j] = u
        x = smap.Phi @ X[j] + smap.E[0] * u + W[j]
        X[j + 1] = x
        if not x @ x <= divergence_norm ** 2:
            status, k = Status.DIVERGED, j + 1
            break
        n_log = len(ctrl.log)
        u = ctrl.step(t[j + 1], x)
        if len(ctrl.log) > n_log:
            if not math.isfinite(u):
                status, k = Status.NAN_CONTROL, j + 1
                break
            if ctrl.capped:  # the batched simulator has the cap only, no accumulation guard
                status, k = Status.CAPPED, j + 1
                break
    U[k] = ctrl.u
    return SimResult.from_run(
        t=t[:k + 1], x=X[:k + 1], u=U[:k + 1], d=np.asarray(disturbance(t[:k + 1])),
        surfaces=strategy.surfaces, log=ctrl.log, status=status, status_time=float(t[k]),
        simulator="py_rollout", strategy=strategy.name, dt=dt, delta=strategy.delta,
        state_names=plant.state_names)


def initial_states(x0: np.ndarray, n_traj: int = N_TRAJ, seed: int = 0) -> np.ndarray:
    """The paper's ``x0`` and ``n_traj - 1`` rescaled, sign-flipped variants of it."""
    rng = np.random.default_rng(seed)
    others = x0 * rng.uniform(0.2, 1.5, (n_traj - 1, x0.size)) \
        * rng.choice([-1.0, 1.0], (n_traj - 1, x0.size))
    return np.vstack([x0, others])


def _parting_explained(ref: SimResult, got: SimResult, strategy: Strategy, i: int) -> bool:
    """Whether a guard sits within rounding of zero where the runs part (trigger ``i``).

    Evaluates the guards of the mode in force on both recorded states, from the common
    trigger ``i - 1`` to the first of the two differing instants: a decision that
    rounding can flip shows as a guard of opposite signs on the two states, or one below
    ``1e-9`` of that guard's largest magnitude in the window.
    """
    dt = ref.dt
    t_prev = ref.trigger_times[i - 1]
    k0 = int(round(t_prev / dt))
    tail = [a[i] for a in (ref.trigger_times, got.trigger_times) if len(a) > i]
    k1 = int(round(min(tail) / dt)) if tail else min(len(ref.t), len(got.t)) - 1
    mode = next(m for m in strategy.modes if m.name == ref.trigger_mode[i - 1])
    xs = ref.x[k0]
    sample = Sample(t_prev, xs, math.sqrt(float(xs @ xs)))
    tt = ref.t[k0 + 1:k1 + 1]
    g_ref = mode.trigger.guards(tt, ref.x[k0 + 1:k1 + 1], sample)
    g_got = mode.trigger.guards(tt, got.x[k0 + 1:k1 + 1], sample)
    flip = (g_ref >= 0) != (g_got >= 0)
    small = np.abs(g_ref) <= 1e-9 * np.max(np.abs(g_ref), axis=0, keepdims=True)
    return bool(np.any(flip | small))


def assert_same_run(ref: SimResult, got: SimResult, strategy: Strategy, *,
                    compare_names: bool = True, rtol: float = 1e-9) -> None:
    """``got`` is ``ref``: statuses, trigger log and states (see the module docstring)."""
    n = min(len(ref.trigger_times), len(got.trigger_times))
    differ = np.flatnonzero(ref.trigger_times[:n] != got.trigger_times[:n])
    if differ.size or len(ref.trigger_times) != len(got.trigger_times):
        i = int(differ[0]) if differ.size else n
        assert i > 0, "the initial samples differ"
        assert _parting_explained(ref, got, strategy, i), (
            f"runs part at trigger {i} without a guard near zero: "
            f"{ref.trigger_times[i - 1:i + 2]} vs {got.trigger_times[i - 1:i + 2]}")
        k = int(round(ref.trigger_times[i - 1] / ref.dt))  # compare up to the parting
        sl = slice(0, i)
    else:
        assert got.status is ref.status, (got.status, ref.status)
        assert got.status_time == ref.status_time
        k = len(ref.t) - 1
        sl = slice(None)
    np.testing.assert_array_equal(got.trigger_times[sl], ref.trigger_times[sl])
    if compare_names:
        np.testing.assert_array_equal(got.trigger_rule[sl], ref.trigger_rule[sl])
    np.testing.assert_array_equal(got.trigger_mode[sl], ref.trigger_mode[sl])
    peak = np.max(np.abs(ref.x[:k + 1]))
    assert np.max(np.abs(got.x[:k + 1] - ref.x[:k + 1])) <= rtol * peak
    upeak = np.max(np.abs(ref.u[:k + 1])) or 1.0
    assert np.max(np.abs(got.u[:k + 1] - ref.u[:k + 1])) <= rtol * upeak
    np.testing.assert_allclose(got.trigger_bound[sl], ref.trigger_bound[sl], rtol=1e-9,
                               equal_nan=True)
    np.testing.assert_allclose(got.trigger_bound_paper[sl], ref.trigger_bound_paper[sl],
                               rtol=1e-9, equal_nan=True)


@pytest.fixture(scope="module", params=EXAMPLES)
def example(request):
    return setup(scenario.load(request.param))


def make_strategy(su, name: str, **overrides) -> Strategy:
    """The strategy ``name`` of setup ``su`` with parameter overrides."""
    scale = {"2% of |c^T A x0|": 0.02 * abs(float(su.surfaces.c @ su.plant.A @ su.x0)),
             "1% of |x0|": 0.01 * float(np.linalg.norm(su.x0))}
    overrides = {k: scale.get(v, v) if isinstance(v, str) and "%" in v else v
                 for k, v in overrides.items()}
    return build_strategy(name, su.plant, su.surfaces,
                          dataclasses.replace(su.params, **overrides))


@pytest.fixture(scope="module")
def ex2():
    return setup(scenario.load("example2"))


@pytest.fixture(scope="module")
def ex3():
    return setup(scenario.load("example3"))


# -- against the reference simulator -------------------------------------------------------
@pytest.mark.slow
class TestAgainstSimulateFixed:
    @pytest.mark.parametrize("name, overrides", STRATEGY_CASES,
                             ids=[f"{n}-{'-'.join(map(str, o.values()))}"
                                  for n, o in STRATEGY_CASES])
    def test_each_trajectory(self, example, name, overrides):
        su = example
        strategy = make_strategy(su, name, **overrides)
        X0 = initial_states(su.x0)
        res = simulate_batched(su.plant, strategy, su.disturbance, X0, t_final=T_FINAL)
        assert len(res) == N_TRAJ
        for b in range(N_TRAJ):
            ref = simulate_fixed(su.plant, Controller(strategy), su.disturbance, X0[b],
                                 t_final=T_FINAL)
            got = res.to_sim_result(b)
            if ref.status is Status.DIVERGED:  # block-dependent in the reference
                assert got.status is Status.DIVERGED
                continue
            assert_same_run(ref, got, strategy)
            np.testing.assert_array_equal(res.trigger_times(b), ref.trigger_times)
            assert res.status_of(b) is ref.status
            assert res.status[b] == ref.status.value

    def test_comparison_catches_a_different_run(self, ex2):
        """The helper fails runs that part without a guard near zero."""
        a = simulate_fixed(ex2.plant, ex2.controller(), ex2.disturbance, ex2.x0, t_final=1.0)
        b = simulate_fixed(ex2.plant, ex2.controller(), ex2.disturbance, 1.3 * ex2.x0,
                           t_final=1.0)
        with pytest.raises(AssertionError):
            assert_same_run(a, b, ex2.strategy)

    def test_summary_matches_the_reference_run(self, example):
        su = example
        X0 = initial_states(su.x0)
        res = simulate_batched(su.plant, su.strategy, su.disturbance, X0, t_final=T_FINAL,
                               record=False)
        for b in range(N_TRAJ):
            ref = simulate_fixed(su.plant, su.controller(), su.disturbance, X0[b],
                                 t_final=T_FINAL)
            K = len(ref.t) - 1
            iv = ref.inter_event_times
            assert res.n_triggers[b] == ref.n_triggers
            assert res.stop_index[b] == K and res.status_time[b] == ref.status_time
            if iv.size:
                assert res.inter_event_min[b] == pytest.approx(iv.min(), abs=1e-12)
                assert res.inter_event_median[b] == pytest.approx(np.median(iv), abs=1e-12)
            assert res.final_norm[b] == pytest.approx(np.linalg.norm(ref.x[-1]), rel=1e-9)
            for got, mask in ((res.first_entry_D[b], ref.in_cone),
                              (res.first_entry_Dstar[b], ref.in_practical_cone)):
                want = ref.t[np.argmax(mask)] if mask.any() else np.nan
                np.testing.assert_equal(got, want)
            assert res.frac_D[b] == ref.in_cone.mean()
            assert res.frac_Dstar[b] == ref.in_practical_cone.mean()
            assert res.max_abs_u[b] == pytest.approx(np.max(np.abs(ref.u)), rel=1e-9)
            assert res.int_u2[b] == pytest.approx(np.sum(ref.u[:-1] ** 2) * ref.dt, rel=1e-9)


# -- per-trajectory stops, dwell: against the grid-point oracle ----------------------------
class TestStops:
    @pytest.mark.slow
    def test_divergence_per_trajectory(self):
        """Example 3 with ``at_trigger`` diverges from some initial states, not others."""
        su = setup(scenario.load("example3"))
        strategy = make_strategy(su, "practical_cone", mode_switch="at_trigger")
        X0 = initial_states(su.x0)
        t_final = 6.0
        res = simulate_batched(su.plant, strategy, su.disturbance, X0, t_final=t_final)
        assert set(res.status) == {Status.DIVERGED.value, Status.COMPLETE.value}
        for b in range(N_TRAJ):
            ref = py_rollout(su.plant, strategy, su.disturbance, X0[b], t_final=t_final)
            got = res.to_sim_result(b)
            assert_same_run(ref, got, strategy)
            if got.status is Status.DIVERGED:
                K = res.stop_index[b]
                assert np.linalg.norm(got.x[-1]) > 1e9 >= np.linalg.norm(got.x[-2])
                np.testing.assert_array_equal(res.x[K:, b], np.broadcast_to(
                    res.x[K, b], res.x[K:, b].shape))  # frozen from the stop on
                assert res.final_norm[b] == np.linalg.norm(res.x[K, b])
            # the reference agrees up to its own (block-wise) divergence test
            fixed = simulate_fixed(su.plant, Controller(strategy), su.disturbance, X0[b],
                                   t_final=t_final)
            assert fixed.status is got.status
            m = len(fixed.trigger_times)
            np.testing.assert_array_equal(got.trigger_times[:m], fixed.trigger_times)
            assert got.status_time >= fixed.status_time

    def test_divergence_threshold_per_trajectory(self):
        su = setup(scenario.load("example1"))
        X0 = initial_states(su.x0)
        limit = 1.05 * float(np.median(np.linalg.norm(X0, axis=1)))
        res = simulate_batched(su.plant, su.strategy, su.disturbance, X0, t_final=1.0,
                               divergence_norm=limit)
        assert set(res.status) == {Status.DIVERGED.value, Status.COMPLETE.value}
        for b in range(N_TRAJ):
            ref = py_rollout(su.plant, su.strategy, su.disturbance, X0[b], t_final=1.0,
                             divergence_norm=limit)
            assert_same_run(ref, res.to_sim_result(b), su.strategy)

    @pytest.mark.parametrize("name", ["example2", "example3"])
    def test_trigger_cap_per_trajectory(self, name):
        su = setup(scenario.load(name))
        X0 = initial_states(su.x0)
        cap = 40
        res = simulate_batched(su.plant, su.strategy, su.disturbance, X0, t_final=T_FINAL,
                               max_triggers=cap)
        capped = res.status == Status.CAPPED.value  # issue 8: the cap is not "zeno"
        assert capped.any()
        np.testing.assert_array_equal(res.n_triggers[capped], cap)
        assert np.all(res.n_triggers[~capped] < cap)
        for b in range(N_TRAJ):
            ref = simulate_fixed(su.plant, Controller(su.strategy, max_triggers=cap),
                                 su.disturbance, X0[b], t_final=T_FINAL)
            assert_same_run(ref, res.to_sim_result(b), su.strategy)

    @pytest.mark.parametrize("name, min_dwell", [("example1", 0.05), ("example2", 0.01),
                                                 ("example3", 0.004)])
    @pytest.mark.slow
    def test_min_dwell(self, name, min_dwell):
        su = setup(scenario.load(name))
        X0 = initial_states(su.x0, 6)
        res = simulate_batched(su.plant, su.strategy, su.disturbance, X0, t_final=T_FINAL,
                               min_dwell=min_dwell)
        steps = round(min_dwell / su.scenario["dt"])
        for b in range(len(X0)):
            ref = py_rollout(su.plant, su.strategy, su.disturbance, X0[b], t_final=T_FINAL,
                             min_dwell=min_dwell)
            got = res.to_sim_result(b)
            assert_same_run(ref, got, su.strategy)
            gaps = np.round(np.diff(got.trigger_times) / got.dt).astype(int)
            assert np.all(gaps >= steps)
            # a trigger flagged as postponed fires exactly one dwell after the last one
            assert np.all(gaps[got.trigger_dwell[1:]] == steps)
        assert res.trigger_dwell.any()


    def test_non_finite_control_per_trajectory(self, ex2):
        """An infinite gain in the cone mode: ``nan_control`` at the first switch into it."""
        reach, cone = ex2.strategy.modes
        bad = dataclasses.replace(cone, law=dataclasses.replace(cone.law, K=math.inf))
        strategy = dataclasses.replace(ex2.strategy, modes=(reach, bad))
        X0 = initial_states(ex2.x0)
        res = simulate_batched(ex2.plant, strategy, ex2.disturbance, X0, t_final=T_FINAL)
        assert Status.NAN_CONTROL.value in set(res.status)
        for b in range(N_TRAJ):
            ref = simulate_fixed(ex2.plant, Controller(strategy), ex2.disturbance, X0[b],
                                 t_final=T_FINAL)
            assert res.status_of(b) is ref.status
            assert res.status_time[b] == ref.status_time
            np.testing.assert_array_equal(res.trigger_times(b), ref.trigger_times)


# -- properties of the batch itself ---------------------------------------------------------
class TestBatch:
    def test_deterministic(self, ex3):
        X0 = initial_states(ex3.x0)
        runs = [simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=1.0)
                for _ in range(2)]
        a, b = runs
        np.testing.assert_array_equal(a.x, b.x)
        for f in ("trigger_step", "trigger_traj", "trigger_code", "trigger_u", "int_u2",
                  "inter_event_median", "frac_Dstar"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))

    def test_trajectories_do_not_interact(self, ex3):
        X0 = initial_states(ex3.x0)
        res = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=1.0)
        for b in (0, 5):
            one = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0[b],
                                   t_final=1.0)
            np.testing.assert_array_equal(one.trigger_times(0), res.trigger_times(b))
            np.testing.assert_allclose(one.x[:, 0], res.x[:, b], rtol=0,
                                       atol=1e-12 * np.max(np.abs(res.x[:, b])))

    def test_record_false_keeps_the_summary(self, ex3):
        X0 = initial_states(ex3.x0)
        kw = dict(t_final=1.0)
        a = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, **kw)
        b = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, record=False, **kw)
        assert b.x is None
        for f in ("status_time", "n_triggers", "inter_event_min", "final_norm",
                  "first_entry_Dstar", "frac_D", "max_abs_u", "int_u2", "trigger_u"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        with pytest.raises(ValueError, match="record=True"):
            b.to_sim_result(0)

    def test_block_size_does_not_matter(self, ex3):
        X0 = initial_states(ex3.x0, 4)
        a = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5)
        b = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5,
                             block=7)
        np.testing.assert_array_equal(a.x, b.x)
        np.testing.assert_array_equal(a.frac_D, b.frac_D)
        np.testing.assert_array_equal(a.first_entry_D, b.first_entry_D)

    def test_disturbance_scale(self, ex3):
        X0 = initial_states(ex3.x0, 3)
        res = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5,
                               disturbance_scale=[1.0, 0.0, 0.5])
        one = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0[0], t_final=0.5)
        calm = simulate_batched(ex3.plant, ex3.strategy, Zero(), X0[1], t_final=0.5)
        np.testing.assert_array_equal(res.trigger_times(0), one.trigger_times(0))
        np.testing.assert_array_equal(res.trigger_times(1), calm.trigger_times(0))
        np.testing.assert_allclose(res.x[:, 1], calm.x[:, 0], rtol=0,
                                   atol=1e-12 * np.max(np.abs(calm.x)))
        np.testing.assert_allclose(res.to_sim_result(2).d, 0.5 * ex3.disturbance(
            res.t[:res.stop_index[2] + 1]))
        with pytest.raises(ValueError, match="d_max"):
            simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5,
                             disturbance_scale=2.0)

    def test_result_type_and_lists(self, ex3):
        X0 = initial_states(ex3.x0, 3)
        res = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5)
        assert isinstance(res, BatchResult)
        assert res.x.shape == (len(res.t), 3, ex3.plant.n)
        assert sum(len(res.trigger_times(b)) for b in range(3)) == res.trigger_step.size
        assert set(res.trigger_rules(0)) <= set(res.rule_names)
        assert res.trigger_rules(0)[0] == "initial"
        assert set(res.trigger_modes(1)) <= {m.name for m in ex3.strategy.modes}
        with pytest.raises(IndexError):
            res.trigger_times(3)


    def test_without_the_trigger_table(self, ex3, monkeypatch):
        """Resolving each trigger's rule directly gives what the lookup table gives."""
        import smcone.sim_batched as sbm

        X0 = initial_states(ex3.x0, 4)
        a = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5)
        monkeypatch.setattr(sbm, "_TABLE_BITS", 0)
        b = simulate_batched(ex3.plant, ex3.strategy, ex3.disturbance, X0, t_final=0.5)
        for f in ("trigger_step", "trigger_traj", "trigger_code", "trigger_mode_index",
                  "trigger_u", "x"):
            np.testing.assert_array_equal(getattr(a, f), getattr(b, f))

    def test_laws_with_different_rows(self, ex2):
        """Modes whose laws differ in ``c^T A`` and ``c^T B`` (the general law path)."""
        reach, cone = ex2.strategy.modes
        law = dataclasses.replace(cone.law, cA=1.1 * cone.law.cA, cB=0.9 * cone.law.cB)
        strategy = dataclasses.replace(ex2.strategy,
                                       modes=(reach, dataclasses.replace(cone, law=law)))
        X0 = initial_states(ex2.x0)
        res = simulate_batched(ex2.plant, strategy, ex2.disturbance, X0, t_final=T_FINAL)
        for b in range(N_TRAJ):
            ref = simulate_fixed(ex2.plant, Controller(strategy), ex2.disturbance, X0[b],
                                 t_final=T_FINAL)
            assert_same_run(ref, res.to_sim_result(b), strategy)

    def test_shorter_than_a_step(self, ex2):
        # issue 8: a horizon shorter than one step is refused (it used to "complete" at
        # t = 0 with zero steps), by both simulators alike
        with pytest.raises(ValueError, match="shorter than one step"):
            simulate_batched(ex2.plant, ex2.strategy, ex2.disturbance,
                             initial_states(ex2.x0, 2), t_final=1e-4)
        with pytest.raises(ValueError, match="shorter than one step"):
            simulate_fixed(ex2.plant, ex2.controller(), ex2.disturbance, ex2.x0,
                           t_final=1e-4)


class TestErrors:
    @pytest.mark.parametrize("kwargs, exc, match", [
        (dict(X0=np.zeros((3, 3))), ValueError, r"X0 must have shape \(B, 2\)"),
        (dict(X0=np.array([[np.nan, 1.0]])), ValueError, "non-finite"),
        (dict(t_final=-1.0), ValueError, "t_final"),
        (dict(dt=0.0), ValueError, "dt must be"),
        (dict(min_dwell=-1.0), ValueError, "min_dwell"),
        (dict(max_triggers=0), ValueError, "max_triggers"),
        (dict(disturbance_scale=[1.0, 2.0, 3.0]), ValueError, "disturbance_scale"),
        (dict(t_finall=1.0), TypeError, "t_finall"),
    ])
    def test_bad_arguments(self, ex2, kwargs, exc, match):
        args = dict(X0=ex2.x0, t_final=0.1)
        args.update(kwargs)
        X0 = args.pop("X0")
        with pytest.raises(exc, match=match):
            simulate_batched(ex2.plant, ex2.strategy, ex2.disturbance, X0, **args)

    def test_three_modes(self, ex2):
        strategy = dataclasses.replace(ex2.strategy, modes=ex2.strategy.modes * 2)
        with pytest.raises(ValueError, match="one or two modes"):
            simulate_batched(ex2.plant, strategy, ex2.disturbance, ex2.x0, t_final=0.1)

    def test_rule_without_kernel(self, ex2):
        class Custom:
            name = "custom"

            def guard(self, t, X, sample):
                return np.full(X.shape[0], -1.0)

        mode = Mode("custom", ex2.strategy.modes[0].law, AnyOf(Custom()))
        strategy = dataclasses.replace(ex2.strategy, modes=(mode,), region="always")
        with pytest.raises(TypeError, match="Custom"):
            simulate_batched(ex2.plant, strategy, ex2.disturbance, ex2.x0, t_final=0.1)
