"""Tests for :mod:`smcone.surfaces`: θ, Hurwitz checks, S ⊂ D, membership, design."""

from __future__ import annotations

import re

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from smcone import build, scenario
from smcone.errors import SurfaceError
from smcone.plant import LinearPlant, controllability_matrix
from smcone.surfaces import SlidingSurfaces, design_surfaces, reduced_matrix

# The paper's printed angles: θ ≈ 173π/225 (Ex. 1), 87π/100 (Ex. 2), 161π/180 (Ex. 3).
PAPER_THETA = {"example1": (173, 225), "example2": (87, 100), "example3": (161, 180)}


def _surfaces(name: str) -> SlidingSurfaces:
    return build.setup(scenario.load(name)).surfaces


def _theta_by_hand(c_hat, c_check) -> float:
    """θ = π − arccos(ĉ·č / (|ĉ||č|)), the paper's definition, written out again."""
    c_hat, c_check = np.asarray(c_hat, float), np.asarray(c_check, float)
    cosv = c_hat @ c_check / np.sqrt((c_hat @ c_hat) * (c_check @ c_check))
    return float(np.pi - np.arccos(cosv))


@pytest.mark.parametrize("name", sorted(PAPER_THETA))
def test_theta_matches_paper(name):
    surf = _surfaces(name)
    num, den = PAPER_THETA[name]
    assert surf.theta == pytest.approx(_theta_by_hand(surf.c_hat, surf.c_check), abs=1e-14)
    # The paper rounds θ/π to a fraction with denominator 225, 100 or 180. The actual
    # values are θ/π = 0.768876 (172.997/225), 0.869779 (86.978/100), 0.894497
    # (161.009/180): |θ − paper| = 4.0e-5, 6.9e-4 and 1.6e-4 rad. So (i) the printed
    # numerator is the nearest integer to den·θ/π, and (ii) |θ − paper| < 1e-3 rad,
    # well inside the worst rounding error of such a fraction, π/(2·den) >= 7e-3 rad.
    assert round(den * surf.theta / np.pi) == num
    assert abs(surf.theta - num * np.pi / den) < 1e-3
    # θ and the wedge opening are supplementary (module docstring).
    assert surf.theta + surf.opening == pytest.approx(np.pi, abs=1e-14)


def test_non_hurwitz_surface_lists_eigenvalues():
    sc = scenario.load("example1")
    plant = build.make_plant(sc)
    # c1 = 0: A11 - A12 c1^T = A11 = [[0, 1], [0, 2.1]], eigenvalues 0 and 2.1.
    c_bad = np.array([0.0, 0.0, 1.0])
    with pytest.raises(SurfaceError, match=r"c_hat1\^T is not Hurwitz: eigenvalues") as ei:
        SlidingSurfaces(plant, sc["surfaces.c"], c_bad, sc["surfaces.c_check"])
    printed = str(ei.value).split("eigenvalues")[1]
    listed = sorted(float(v) for v in re.findall(r"-?\d+\.\d*", printed))
    expected = sorted(np.linalg.eigvals(reduced_matrix(plant, c_bad)).real)
    np.testing.assert_allclose(listed, expected, atol=1e-4)  # printed with 4 digits
    # The same surfaces are accepted when the check is switched off.
    SlidingSurfaces(plant, sc["surfaces.c"], c_bad, sc["surfaces.c_check"], check_hurwitz=False)


def test_non_hurwitz_scalar_case():
    plant = LinearPlant([[0.0, 1.0], [1.96, 0.0]], [0.0, 2.0])
    # n = 2: A11 - A12 c1 = 0 - 1 * (-1) = +1.
    with pytest.raises(SurfaceError, match=r"eigenvalues \[1\.\]"):
        SlidingSurfaces(plant, [-1.0, 1.0], [1.32, 1.0], [4.1, 1.0])


def test_surface_must_see_input():
    plant = LinearPlant([[0.0, 1.0], [1.96, 0.0]], [0.0, 2.0])
    with pytest.raises(SurfaceError, match="c_check\\^T B = 0"):
        SlidingSurfaces(plant, [2.1, 1.0], [1.32, 1.0], [1.0, 0.0])


def test_wrong_length_normal():
    plant = LinearPlant([[0.0, 1.0], [1.96, 0.0]], [0.0, 2.0])
    with pytest.raises(SurfaceError, match="c must have 2 entries"):
        SlidingSurfaces(plant, [2.1, 1.0, 0.0], [1.32, 1.0], [4.1, 1.0])


def _points_on_S(c: np.ndarray, rng, m: int = 4000) -> np.ndarray:
    """Random points of S = {c^T x = 0}: project Gaussian points onto the hyperplane."""
    X = rng.normal(size=(m, c.size)) * 10.0
    return X - np.outer(X @ c, c) / (c @ c)


@pytest.mark.parametrize("name, inside", [("example1", False), ("example2", True),
                                          ("example3", False)])
def test_surface_inside_cone(name, inside):
    surf = _surfaces(name)
    assert surf.surface_inside_cone is inside
    a, b, resid = surf.convex_weights()
    if name == "example2":
        # n = 2: any c is in span(ĉ, č); S ⊂ D needs a b >= 0. Here c = 0.719 ĉ + 0.281 č.
        assert resid < 1e-12 and a > 0 and b > 0
    else:
        # n = 3, 5: c is not in span(ĉ, č) (relative residuals 0.134 and 0.410), so S
        # contains points with ŝ = š = 1 that lie outside D.
        assert resid > 0.1
    # Independent check by sampling points of S.
    X = _points_on_S(surf.c, np.random.default_rng(0))
    frac_in = surf.in_cone(X).mean()
    if inside:
        assert frac_in == 1.0
    else:
        assert frac_in < 0.99  # a positive fraction of S is outside D


def test_surface_in_span_but_not_convex():
    # c in span(ĉ, č) (n = 2) but outside the wedge: c = -0.32 ĉ + 1.32 č (a b < 0).
    plant = LinearPlant([[0.0, 1.0], [1.96, 0.0]], [0.0, 2.0])
    surf = SlidingSurfaces(plant, [5.0, 1.0], [1.32, 1.0], [4.1, 1.0])
    a, b, resid = surf.convex_weights()
    assert resid < 1e-12 and a * b < 0
    assert surf.surface_inside_cone is False
    X = _points_on_S(surf.c, np.random.default_rng(1), 200)
    assert not surf.in_cone(X).any()  # S meets D only at the origin here


@settings(max_examples=50, deadline=None)
@given(st.sampled_from(sorted(PAPER_THETA)),
       arrays(float, (20, 5), elements=st.floats(-1e3, 1e3, allow_nan=False)),
       st.floats(0.0, 50.0))
def test_membership_matches_definition(name, X, delta):
    surf = SURF_CACHE.setdefault(name, _surfaces(name))
    X = X[:, :surf.plant.n]
    s = X @ surf.c
    prod = (X @ surf.c_hat) * (X @ surf.c_check)
    np.testing.assert_array_equal(surf.in_cone(X), prod <= 0)
    np.testing.assert_array_equal(surf.in_practical_cone(X, delta),
                                  (prod <= 0) | (np.abs(s) <= delta))
    vs, vh, vc = surf.values(X)
    np.testing.assert_allclose(vs, s, rtol=1e-12, atol=1e-9)
    # shape (...) is kept for a single state
    assert surf.in_cone(X[0]).shape == ()


SURF_CACHE: dict[str, SlidingSurfaces] = {}


@st.composite
def plants_and_poles(draw):
    n = draw(st.integers(2, 5))
    elems = st.floats(-2.0, 2.0, allow_nan=False)
    A = draw(arrays(float, (n, n), elements=elems))
    B = draw(arrays(float, (n,), elements=elems))
    assume(np.linalg.norm(B) > 0.1)
    sv = np.linalg.svd(controllability_matrix(A, B / np.linalg.norm(B)), compute_uv=False)
    assume(sv[-1] > 1e-3 * sv[0])
    # distinct real poles in [-5, -0.5] (place_poles needs distinct poles for a SISO pair)
    poles = draw(st.lists(st.floats(0.5, 5.0), min_size=n - 1, max_size=n - 1,
                          unique=True))
    poles = -np.sort(np.array(poles))
    assume(n == 2 or np.min(np.diff(np.sort(poles))) > 0.1)
    return A, B, poles


@settings(max_examples=40, deadline=None)
@given(plants_and_poles())
def test_design_surfaces_places_poles(case):
    A, B, poles = case
    plant = LinearPlant(A, B)
    surf = design_surfaces(plant, poles)
    eig = np.sort(np.linalg.eigvals(reduced_matrix(plant, surf.c)).real)
    # place_poles is exact up to the conditioning of the pair; 1e-6 relative is loose
    # enough for the filtered pairs (controllability matrix condition < 1e3).
    np.testing.assert_allclose(eig, np.sort(poles), rtol=1e-6, atol=1e-8)
    for M in surf.reduced_matrices().values():
        assert np.max(np.linalg.eigvals(M).real) < 0


@settings(max_examples=40, deadline=None)
@given(plants_and_poles())
def test_design_surfaces_nests_S_in_D_in_regular_coordinates(case):
    # With B = b e_n the transform is the identity, so the regular-form midpoint
    # construction c = (ĉ + č)/2 is what the plant sees: S ⊂ D.
    A, B, poles = case
    B = np.zeros_like(B)
    B[-1] = 1.5
    assume(np.linalg.matrix_rank(controllability_matrix(A, B)) == A.shape[0])
    sv = np.linalg.svd(controllability_matrix(A, B), compute_uv=False)
    assume(sv[-1] > 1e-3 * sv[0])
    surf = design_surfaces(LinearPlant(A, B), poles)
    assert surf.surface_inside_cone
    X = _points_on_S(surf.c, np.random.default_rng(2), 500)
    assert surf.in_cone(X).all()


def test_design_surfaces_nests_S_in_D_for_any_B():
    plant = LinearPlant(np.diag([1.0, 0.0, -1.0]), [1.0, 1.0, 1.0])
    surf = design_surfaces(plant, [-1.0, -2.0])
    a, b, _ = surf.convex_weights()
    assert a * b >= 0  # measured: a = -0.390, b = +0.390
    assert surf.surface_inside_cone


def test_design_surfaces_rejects_bad_poles():
    plant = LinearPlant([[0.0, 1.0], [1.96, 0.0]], [0.0, 2.0])
    with pytest.raises(SurfaceError, match="n-1 = 1 entries"):
        design_surfaces(plant, [-1.0, -2.0])
    with pytest.raises(SurfaceError, match="negative real parts"):
        design_surfaces(plant, [0.5])
