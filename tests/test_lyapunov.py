"""Tests for :mod:`smcone.lyapunov`: the common-P decision against an exact criterion.

For two Hurwitz 2x2 matrices, Shorten & Narendra (1998/2003) give a closed-form test: a
common quadratic Lyapunov function exists iff neither ``A1 A2`` nor ``A1 A2^{-1}`` has a
negative real eigenvalue. It is independent of the barrier method in ``common_lyapunov``.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from smcone import build, scenario
from smcone.lyapunov import common_lyapunov


def shorten_narendra(A1: np.ndarray, A2: np.ndarray) -> tuple[bool, float]:
    """(CQLF exists, distance of the spectra from the negative real axis).

    The distance is min over eigenvalues λ with Re λ < 0 of |Im λ| / |λ| (1 if none):
    when it is tiny the answer is a borderline case and the numerical decision of an LMI
    solver is not meaningful.
    """
    exists, dist = True, 1.0
    for M in (A1 @ A2, A1 @ np.linalg.inv(A2)):
        for lam in np.linalg.eigvals(M):
            if lam.real < 0:
                rel = abs(lam.imag) / abs(lam)
                dist = min(dist, rel)
                if rel <= 1e-12:
                    exists = False
    return exists, dist


def _check_certificate(res, mats):
    """P > 0 and A_j^T P + P A_j < 0 for every j, by eigenvalues."""
    P = res.P
    np.testing.assert_array_equal(P, P.T)
    assert np.linalg.eigvalsh(P)[0] > 0
    for M, reported in zip(mats, res.max_eig, strict=True):
        top = np.linalg.eigvalsh(M.T @ P + P @ M)[-1]
        assert top < 0
        assert top == pytest.approx(reported, rel=1e-9, abs=1e-12)


@st.composite
def stable_2x2(draw):
    """A Hurwitz 2x2 matrix: a random G shifted so that max Re λ = -margin."""
    G = draw(arrays(float, (2, 2), elements=st.floats(-4.0, 4.0, allow_nan=False)))
    margin = draw(st.floats(0.1, 3.0))
    return G - (np.linalg.eigvals(G).real.max() + margin) * np.eye(2)


@pytest.mark.slow
@settings(max_examples=120, deadline=None)
@given(stable_2x2(), stable_2x2())
def test_common_lyapunov_matches_shorten_narendra(A1, A2):
    exists, dist = shorten_narendra(A1, A2)
    # A spectrum within 1e-2 (relative) of the negative real axis is a borderline pair:
    # the optimal margin t* is then of order 1e-4 or smaller and the decision is not
    # robust. Outside that band the criterion and the LMI must agree.
    assume(not exists or dist > 1e-2)
    res = common_lyapunov([A1, A2])
    assert res.exists == exists
    if exists:
        _check_certificate(res, [A1, A2])
    else:
        assert res.margin <= 1e-6  # no strictly feasible P: t* = 0 up to the barrier gap


def test_seeded_pairs_cover_both_outcomes():
    # Hypothesis may draw lopsided samples; a seeded batch makes sure both answers occur.
    rng = np.random.default_rng(7)
    seen = {True: 0, False: 0}
    while min(seen.values()) < 8:
        A1, A2 = rng.normal(size=(2, 2)) * 2, rng.normal(size=(2, 2)) * 2
        if max(np.linalg.eigvals(A1).real.max(), np.linalg.eigvals(A2).real.max()) > -0.1:
            continue
        exists, dist = shorten_narendra(A1, A2)
        if exists and dist < 1e-2:
            continue
        assert common_lyapunov([A1, A2]).exists == exists
        seen[exists] += 1


def _boundary_pair(name):
    M = build.setup(scenario.load(name)).surfaces.reduced_matrices()
    return [M["c_hat"], M["c_check"]]


def test_example1_has_no_common_P():
    A1, A2 = _boundary_pair("example1")
    # A1 A2 has the negative real eigenvalues -24.53 and -5.94: no CQLF exists.
    exists, _ = shorten_narendra(A1, A2)
    assert not exists
    res = common_lyapunov([A1, A2])
    assert not res.exists
    # The best margin is t* = 0 (reached only by P -> 0): |margin| within the gap.
    assert abs(res.margin) <= max(res.gap, 1e-9)


def test_example3_has_common_P():
    mats = _boundary_pair("example3")  # 4x4: no closed-form test, check the certificate
    res = common_lyapunov(mats)
    assert res.exists and res.margin > 0
    _check_certificate(res, mats)


def test_example2_scalar_case():
    mats = _boundary_pair("example2")  # 1x1: -1.32 and -4.1, P = any positive number
    res = common_lyapunov(mats)
    assert res.exists
    _check_certificate(res, mats)


def test_unstable_matrix_has_no_P():
    res = common_lyapunov([np.array([[0.1, 1.0], [0.0, -1.0]]), -np.eye(2)])
    assert not res.exists
