"""The sampled-reaching condition (smcone/reaching.py): one control period of law (7) must
not carry the state across D* where it crosses it. Designs that broke it diverged although
every hypothesis of the paper held; `smcone check` reports it and `smcone design` meets it."""

from __future__ import annotations

import functools
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from smcone import build, scenario
from smcone.checks import hypotheses
from smcone.design import DEFAULT_REACH_FRACTION, design_scenario, scenario_toml
from smcone.errors import DesignError
from smcone.reaching import path_on_surface, sampled_reaching

CF = Path(__file__).resolve().parents[1] / "models" / "crazyflie.toml"
NAME = "sampled reaching sees D*"
# The Crazyflie plant at a 5 kHz loop from a 0.3 rad pitch: the design of docs/design.md
# (band 0.03) that passed every paper hypothesis and diverged within 0.1 s.
CF_5KHZ = ["dt=2e-4", "x0=[0,0,0.3,0,0]", "t_final=1", "simulator=fixed"]
POLES = [-3, -4.5, -6, -7.5]


def _check(su):
    return next(c for c in hypotheses(su) if c.name.startswith(NAME))


def _designed(sc, **kw) -> scenario.Scenario:
    text = scenario_toml(sc, design_scenario(sc, **kw), name="cf", command="c")
    return scenario.from_dict(tomllib.loads(text), name="cf")


@functools.cache
def _cf_widened():
    sc = scenario.override(scenario.load(CF), CF_5KHZ)
    des = design_scenario(sc, poles=POLES)
    text = scenario_toml(sc, des, name="cf", command="c")
    return des, scenario.from_dict(tomllib.loads(text), name="cf")


def _run(sc):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return build.run(sc)[0]


def test_sliding_path_stays_on_the_surface_and_follows_the_reduced_dynamics():
    su = build.setup(scenario.load("quadrotor_designed"))
    t, X = path_on_surface(su.plant, su.surfaces.c, su.x0)
    assert np.abs(X @ su.surfaces.c).max() < 1e-12 * np.abs(X).max()
    # the move onto S is along B: x0 and the path's start differ by a multiple of B
    d = X[0] - su.x0
    B = su.plant.B.reshape(-1)
    assert np.linalg.norm(d - (d @ B) / (B @ B) * B) < 1e-12
    assert np.linalg.norm(X[-1]) < 1e-2 * np.linalg.norm(X[0])  # 10 slowest time constants


def test_ratio_is_the_step_over_the_width_by_hand():
    su = build.setup(scenario.load("quadrotor_designed"))
    p, s = su.params, su.surfaces
    r = sampled_reaching(su.plant, s.c, s.c_hat, s.c_check, k0=p.k0, k1=p.k1, sigma=p.sigma,
                         beta=p.beta, delta=p.delta, dt=1e-3, x0=su.x0)
    cB = float(s.c @ su.plant.B)
    step = 1e-3 * (p.k0 + p.beta + abs(cB) * su.plant.d_max + (p.k1 + p.sigma) * r.at_norm)
    assert r.step == pytest.approx(step, rel=1e-12)
    assert r.width >= 2 * p.delta and r.ratio == pytest.approx(r.step / r.width, rel=1e-12)
    assert r.band_radius == pytest.approx((2 * p.delta / 1e-3 - (step / 1e-3 - (
        p.k1 + p.sigma) * r.at_norm)) / (p.k1 + p.sigma), rel=1e-9)
    # halving the band cannot lower the ratio; doubling dt raises the step
    r2 = sampled_reaching(su.plant, s.c, s.c_hat, s.c_check, k0=p.k0, k1=p.k1, sigma=p.sigma,
                          beta=p.beta, delta=p.delta / 2, dt=1e-3, x0=su.x0)
    assert r2.ratio >= r.ratio


def test_check_fails_on_the_design_that_diverged_and_the_run_diverges():
    sc = scenario.override(scenario.load(CF), CF_5KHZ)
    # x0=None: the design without the sampled-reaching requirement (the old design)
    bad = _designed(sc, poles=POLES, band=0.03, x0=None)
    su = build.setup(bad)
    c = _check(su)
    assert c.holds is False, c.detail
    others = [h for h in hypotheses(su) if h.holds is False and h is not c
              and not h.name.startswith(NAME)]
    assert others == []  # every paper hypothesis holds
    res = _run(bad)
    assert res.status.value == "diverged" and res.t[-1] < 0.2


def test_design_refuses_a_band_too_narrow_and_names_the_narrowest():
    sc = scenario.override(scenario.load(CF), CF_5KHZ)
    with pytest.raises(DesignError, match=r"--band 0.03 is too narrow .* narrowest band "
                                          r"meeting it is δ = 0\.\d+"):
        design_scenario(sc, poles=POLES, band=0.03)


def test_design_widens_the_band_and_the_runs_no_longer_diverge():
    des, base = _cf_widened()
    assert des.reach.ratio <= DEFAULT_REACH_FRACTION * (1 + 1e-9)
    assert "widened" in des.nu_source and des.delta > 0.03
    assert _check(build.setup(base)).holds is True
    # three of the six states of docs/design.md from which the band-0.03 design diverged
    for x0 in ("[0,0,0.3,0,0]", "[0,0,0,2,0]", "[2,0,0,0,0]"):
        res = _run(scenario.override(base, [f"x0={x0}", "t_final=0.5"]))
        assert res.status.value == "complete", x0
        # diverging runs passed 1000 max(|x0|, 1) within 0.1 s; these stay within 5x
        peak = np.linalg.norm(res.x, axis=1).max()
        assert peak < 5 * max(np.linalg.norm(res.x[0]), 1.0), (x0, peak)


def test_at_trigger_reading_is_reported_not_judged():
    su = build.setup(scenario.load("quadrotor_designed", ["triggers.mode_switch=at_trigger"]))
    c = _check(su)
    assert c.holds is None and "at_trigger" in c.detail
