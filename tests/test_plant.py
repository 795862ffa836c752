"""Tests for :mod:`smcone.plant`: validation of ``LinearPlant`` and the regular form (2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from smcone.errors import PlantError
from smcone.plant import LinearPlant, controllability_matrix, regular_form

EPS = np.finfo(float).eps

A2 = [[0.0, 1.0], [1.96, 0.0]]  # Example 2
B2 = [0.0, 2.0]


# -- validation ---------------------------------------------------------------------------
class TestValidation:
    def test_uncontrollable_pair_names_the_rank(self):
        # diag(1, 2) with B = e1: the second mode is unreachable, rank [B, AB] = 1.
        with pytest.raises(PlantError, match=r"not controllable.*rank .*1 < n = 2"):
            LinearPlant([[1.0, 0.0], [0.0, 2.0]], [1.0, 0.0])

    def test_uncontrollable_zero_B(self):
        with pytest.raises(PlantError, match="rank"):
            LinearPlant(A2, [0.0, 0.0])

    @pytest.mark.parametrize("A, B, match", [
        ([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]], [0.0, 1.0], r"square .*got shape \(2, 3\)"),
        (np.zeros((2, 2, 2)), [0.0, 1.0], "square"),
        ([1.0, 2.0], [0.0, 1.0], "square"),
        (A2, [0.0, 1.0, 0.0], r"B must have shape \(2,\).*got \(3,\)"),
        (A2, [[0.0, 1.0], [1.0, 0.0]], r"B must have shape \(2,\)"),
        (A2, [[0.0, 1.0]], r"B must have shape"),
    ])
    def test_wrong_shapes(self, A, B, match):
        with pytest.raises(PlantError, match=match):
            LinearPlant(A, B)

    def test_column_B_is_accepted(self):
        p = LinearPlant(A2, [[0.0], [2.0]])
        assert p.B.shape == (2,)

    @pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
    def test_non_finite_A(self, bad):
        A = np.array(A2)
        A[1, 0] = bad
        with pytest.raises(PlantError, match="A has non-finite"):
            LinearPlant(A, B2)

    @pytest.mark.parametrize("bad", [np.nan, np.inf])
    def test_non_finite_B(self, bad):
        with pytest.raises(PlantError, match="B has non-finite"):
            LinearPlant(A2, [0.0, bad])

    def test_empty_A(self):
        with pytest.raises(PlantError, match="n must be positive, got n = 0"):
            LinearPlant(np.zeros((0, 0)), np.zeros(0))

    def test_not_numbers(self):
        with pytest.raises(PlantError, match="A must be an array of numbers"):
            LinearPlant([["a", 1.0], [0.0, 0.0]], B2)

    @pytest.mark.parametrize("d_max", [-0.1, np.nan, np.inf])
    def test_bad_d_max(self, d_max):
        with pytest.raises(PlantError, match="d_max must be a finite number >= 0"):
            LinearPlant(A2, B2, d_max=d_max)

    def test_state_names_length(self):
        with pytest.raises(PlantError, match="state_names must have 2 entries"):
            LinearPlant(A2, B2, state_names=("a",))

    def test_errors_are_value_errors(self):
        with pytest.raises(ValueError):
            LinearPlant(A2, B2, d_max=-1.0)

    def test_frozen_arrays(self):
        p = LinearPlant(A2, B2, d_max=0.1)
        assert p.n == 2 and p.d_max == 0.1 and p.state_names == ("x1", "x2")
        with pytest.raises(ValueError):
            p.A[0, 0] = 1.0  # read-only: a plant cannot change under a running simulator


# -- regular form -------------------------------------------------------------------------
@st.composite
def controllable_pairs(draw):
    """Random (A, B), n in 2..6, with entries O(1) and a well-conditioned [B, AB, ...]."""
    n = draw(st.integers(2, 6))
    elems = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
    A = draw(arrays(float, (n, n), elements=elems))
    B = draw(arrays(float, (n,), elements=elems))
    scale = draw(st.sampled_from([1e-3, 1.0, 35.0, 1e3]))  # B's size: input scaling b
    B = B * scale
    assume(np.linalg.norm(B) > 1e-6)
    Wc = controllability_matrix(A, B / np.linalg.norm(B))
    sv = np.linalg.svd(Wc, compute_uv=False)
    # keep pairs that are controllable by a clear margin (rank decision not borderline)
    assume(sv[-1] > 1e-6 * sv[0])
    return A, B


@settings(max_examples=60, deadline=None)
@given(controllable_pairs(), st.integers(0, 2**32 - 1))
def test_regular_form_round_trip(pair, seed):
    A, B = pair
    n = A.shape[0]
    rf = LinearPlant(A, B).regular_form()
    T = rf.T
    # T is orthogonal: T T^T = I to a few ulps (a Householder reflection or I).
    np.testing.assert_allclose(T @ T.T, np.eye(n), atol=16 * n * EPS)
    # The regular-form matrix is T A T^T and its blocks are the slices of (2).
    np.testing.assert_allclose(rf.A, T @ A @ T.T, rtol=0,
                               atol=16 * n * EPS * max(1, np.abs(A).max()))
    np.testing.assert_array_equal(rf.A11, rf.A[:-1, :-1])
    assert rf.A12.shape == (n - 1, 1) and rf.A21.shape == (1, n - 1) and rf.A22.shape == (1, 1)
    # B_r = e_n exactly (the docstring promises (0, ..., 0, 1), which (2b) needs).
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    np.testing.assert_array_equal(rf.B, e_n)
    # ... and T B = b e_n: the input scaling b is what turns u into the regular-form input.
    np.testing.assert_allclose(T @ B, rf.b * e_n, atol=16 * n * EPS * np.linalg.norm(B))
    assert abs(abs(rf.b) - np.linalg.norm(B)) <= 16 * n * EPS * np.linalg.norm(B)
    # Round trip of states: T orthogonal so the error is a few ulps of |x|.
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(5, n)) * 10.0 ** rng.uniform(-3, 3, size=(5, 1))
    back = rf.from_regular(rf.to_regular(X))
    np.testing.assert_allclose(back, X, rtol=0,
                               atol=64 * n * EPS * np.abs(X).max())
    # Same dynamics: T (A x + B v) = A_r (T x) + B_r (b v) for any x, v; the error is
    # rounding in two products, a few ulps of the size of the terms.
    x, v = X[0], float(rng.normal())
    scale = np.abs(A).max() * np.abs(x).max() + np.abs(B).max() * abs(v)
    np.testing.assert_allclose(T @ (A @ x + B * v), rf.A @ (T @ x) + rf.B * (rf.b * v),
                               rtol=0, atol=64 * n * n * EPS * scale)
    # Controllability is invariant under the change of coordinates.
    assert np.linalg.matrix_rank(controllability_matrix(rf.A, rf.B)) == n


@settings(max_examples=60, deadline=None)
@given(controllable_pairs(), st.integers(0, 2**32 - 1))
def test_surface_to_regular_preserves_s_up_to_scale(pair, seed):
    A, B = pair
    n = A.shape[0]
    rng = np.random.default_rng(seed)
    c = rng.normal(size=n)
    assume(abs(c @ B) > 1e-3 * np.linalg.norm(c) * np.linalg.norm(B))
    rf = regular_form(A, B)
    cr = rf.surface_to_regular(c)
    assert cr[-1] == 1.0  # the paper's normalisation c = (c1, 1)
    # s_r = c_r^T x_r = c^T T^{-1} T x / last = s / last, last = c^T T^T e_n = c^T B / b:
    # the ratio is the same constant for every x, namely b / (c^T B).
    X = rng.normal(size=(6, n))
    s = X @ c
    sr = rf.to_regular(X) @ cr
    np.testing.assert_allclose(sr, s * rf.b / (c @ B), rtol=1e-9,
                               atol=1e-9 * np.abs(X).max() * np.linalg.norm(c) *
                               abs(rf.b / (c @ B)))


def test_surface_not_seeing_input_raises():
    rf = regular_form(np.array(A2), np.array(B2))
    with pytest.raises(PlantError, match="c\\^T B = 0"):
        rf.surface_to_regular(np.array([1.0, 0.0]))


def test_example3_is_already_regular():
    # (36): B = ω e5. The transform is the identity and the input scaling is b = ω = 35,
    # i.e. the regular-form input is ω u; this is the reading of laws (34)-(35) the
    # scenario uses (docs: example3.toml). c is unchanged because c^T B / b = 35/35 = 1.
    from smcone.build import quadrotor_matrices

    A, B = quadrotor_matrices(9.8, 80.0, 0.3, 0.6, 35.0)
    rf = LinearPlant(A, B).regular_form()
    np.testing.assert_array_equal(rf.T, np.eye(5))
    assert rf.b == 35.0
    c = np.array([0.08, 0.37, 1.89, 1.83, 1.0])
    np.testing.assert_array_equal(rf.surface_to_regular(c), c)
