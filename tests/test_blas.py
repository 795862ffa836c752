"""smcone.blas: runs use one BLAS thread, restore the caller's count, and change no number."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from smcone import blas, build, kernels, scenario, sim_linear

pytestmark = pytest.mark.skipif(not blas.openblas_libraries(),
                                reason="no OpenBLAS mapped into this process (not Linux, "
                                       "or numpy/scipy built on another BLAS)")


def _threads() -> list[int]:
    return [get() for _, get in blas.openblas_libraries()]


def test_single_thread_sets_one_and_restores_the_callers_count():
    with blas.threads(2):
        assert _threads() == [2] * len(_threads())
        with blas.single_thread():
            assert _threads() == [1] * len(_threads())
        assert _threads() == [2] * len(_threads())


def test_a_run_computes_with_one_thread_and_gives_the_callers_count_back(monkeypatch):
    seen = []
    real = sim_linear.simulate_fixed

    def spy(*args, **kwargs):
        seen.append(_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(sim_linear, "simulate_fixed", spy)
    sc = scenario.load("example3", ["t_final=0.2"])
    with blas.threads(2):
        build.run(sc)
        assert _threads() == [2] * len(_threads())
    assert seen and all(t == [1] * len(t) for t in seen)


@pytest.mark.parametrize("simulator", ["fixed", "exact"])
@pytest.mark.parametrize("pure", [True, False], ids=["pure", "default"])
def test_the_thread_count_changes_no_number(simulator, pure):
    """The same run through build.run (one thread) and with two threads, bit for bit (the
    pure fixed-step driver propagates blocks with BLAS products of up to 384 x 384)."""
    sc = scenario.load("example3", ["t_final=2"])
    sim = {"fixed": sim_linear.simulate_fixed, "exact": sim_linear.simulate_exact}[simulator]
    with kernels.pure_path() if pure else contextlib.nullcontext():
        one, su = build.run(sc, simulator=simulator)
        with blas.threads(2):
            sub = build.setup(sc)
            assert _threads() == [2] * len(_threads())
            two = sim(sub.plant, sub.controller(), sub.disturbance, sub.x0,
                      t_final=sc["t_final"], dt=sc["dt"])
    np.testing.assert_array_equal(one.x, two.x)
    np.testing.assert_array_equal(one.trigger_times, two.trigger_times)
