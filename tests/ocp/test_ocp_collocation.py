"""LGR numerics against exactness and against a second method (Gauss–Jacobi roots)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import legendre
from scipy.special import roots_jacobi

from flexmotion.errors import ConfigError
from flexmotion.ocp import Mesh, collocation

EXACT = 1e-12  # "exact" up to round-off, for N ≤ 30 (the brief's requirement)
DEGREES = list(range(1, 31))


@pytest.mark.parametrize("n", DEGREES)
def test_nodes_are_gauss_jacobi_roots_plus_minus_one(n):
    # The interior LGR points are the zeros of P_{N-1}^{(0,1)} (Garg et al. 2010): a second,
    # independent algorithm (scipy's Golub–Welsch) must find the same points.
    tau = collocation.lgr_nodes(n)
    assert tau[0] == -1.0 and np.all(np.diff(tau) > 0) and tau[-1] < 1.0
    if n > 1:
        assert np.max(np.abs(tau[1:] - np.sort(roots_jacobi(n - 1, 0.0, 1.0)[0]))) < EXACT
    c = np.zeros(n + 1)
    c[n - 1 :] = 1.0
    assert np.max(np.abs(legendre.legval(tau, c))) < 1e-12 * n


@pytest.mark.parametrize("n", DEGREES)
def test_quadrature_is_exact_to_degree_2n_minus_2(n):
    tau, w = collocation.lgr_nodes(n), collocation.lgr_weights(n)
    for k in range(2 * n - 1):
        exact = (1.0 - (-1.0) ** (k + 1)) / (k + 1)
        assert abs(w @ tau**k - exact) < EXACT

    # …and not one degree higher: (1 + τ)·Π_{i≥2}(τ − τ_i)² has degree 2N − 1, vanishes at
    # every node (quadrature 0) and has a positive integral (Gauss–Legendre, exact).
    def f(s):
        return (1 + s) * np.prod((s[:, None] - tau[None, 1:]) ** 2, axis=1)

    g, gw = legendre.leggauss(2 * n)
    assert abs(w @ f(tau)) < 1e-3 * (gw @ f(g))


def test_weights_differ_from_the_papers_formula():
    # docs/model.md §8: the paper's (N+1)² denominator makes the weights sum to ≈1.65 for N = 10.
    n = 10
    tau = collocation.lgr_nodes(n)
    p = legendre.legval(tau, np.eye(n)[n - 1])
    paper = (1 - tau) / ((n + 1) ** 2 * p**2)
    assert abs(collocation.lgr_weights(n).sum() - 2.0) < EXACT
    assert abs(paper.sum() - 2.0) > 0.3


@pytest.mark.parametrize("n", DEGREES)
def test_differentiation_matrix_is_exact_on_polynomials_of_degree_n(n):
    d = collocation.lgr_differentiation_matrix(n)
    assert d.shape == (n, n + 1)
    x, tau = collocation.support_points(n), collocation.lgr_nodes(n)
    rng = np.random.default_rng(n)
    for k in range(n + 1):
        derivative = k * tau ** (k - 1) if k else np.zeros(n)
        assert np.max(np.abs(d @ x**k - derivative)) < EXACT * max(1, k)
    # A random polynomial of degree N in the Legendre basis, relative to its size.
    c = rng.standard_normal(n + 1)
    err = d @ legendre.legval(x, c) - legendre.legval(tau, legendre.legder(c))
    assert np.max(np.abs(err)) < EXACT * max(1.0, np.max(np.abs(legendre.legder(c))))


@pytest.mark.parametrize("n", [1, 3, 8, 20, 30])
def test_interpolation_is_exact_on_polynomials(n):
    x = collocation.support_points(n)
    rng = np.random.default_rng(7)
    c = rng.standard_normal(n + 1)
    xe = np.linspace(-1, 1, 37)
    got = collocation.barycentric_interpolate(x, legendre.legval(x, c), xe)
    assert np.max(np.abs(got - legendre.legval(xe, c))) < 1e-11 * np.abs(c).sum()
    # Several rows at once, and the nodes themselves reproduced exactly.
    vals = np.vstack([x**2, np.cos(x)])
    assert np.array_equal(collocation.barycentric_interpolate(x, vals, x), vals)
    assert collocation.barycentric_interpolate(x, x**n, 0.5) == pytest.approx(0.5**n, abs=1e-13)


def test_interpolation_rejects_repeated_points_and_bad_shapes():
    with pytest.raises(ConfigError, match="points"):
        collocation.barycentric_weights([0.0, 1.0, 1.0])
    with pytest.raises(ConfigError, match="values"):
        collocation.barycentric_interpolate([0.0, 1.0], [1.0, 2.0, 3.0], 0.5)
    with pytest.raises(ConfigError, match="`n`"):
        collocation.lgr_nodes(0)


def test_mesh_positions_and_quadrature():
    mesh = Mesh.from_breakpoints([0.0, 0.1, 0.5, 1.0], [3, 5, 4])
    assert mesh.n_points == 12 and mesh.n_nodes == 13
    assert np.allclose(mesh.breakpoints, [0, 0.1, 0.5, 1])
    assert np.all(np.diff(mesh.nodes) > 0) and mesh.nodes[0] == 0 and mesh.nodes[-1] == 1
    # each interval's first node is its left breakpoint, the shared node the next one's
    for k in range(3):
        assert mesh.nodes[mesh.interval_nodes(k)][0] == pytest.approx(mesh.breakpoints[k])
        assert mesh.nodes[mesh.interval_nodes(k)][-1] == pytest.approx(mesh.breakpoints[k + 1])
    s = mesh.nodes[:-1]
    # ∫₀¹ s^k ds exactly (each interval integrates degree ≤ 2N - 2 exactly, here k ≤ 4)
    for k in range(5):
        assert mesh.quadrature_weights @ s**k == pytest.approx(1 / (k + 1), abs=EXACT)
    assert Mesh.uniform(intervals=6, degree=10) == Mesh((1 / 6,) * 6, (10,) * 6)
    with pytest.raises(ConfigError, match="fractions"):
        Mesh((0.5, 0.6), (3, 3))
    with pytest.raises(ConfigError, match="degrees"):
        Mesh((0.5, 0.5), (3,))
    with pytest.raises(ConfigError, match="breakpoints"):
        Mesh.from_breakpoints([0.0, 0.6, 0.4, 1.0], 3)


def test_halved_mesh_keeps_every_breakpoint_and_degree():
    """Mesh.halved: the old breakpoints plus every interval's midpoint, each half the degree
    of its interval, so the same LGR points per unit time twice over."""
    mesh = Mesh.from_breakpoints([0.0, 0.2, 0.7, 1.0], (3, 5, 4))
    halved = mesh.halved()
    np.testing.assert_allclose(halved.breakpoints, [0.0, 0.1, 0.2, 0.45, 0.7, 0.85, 1.0])
    assert halved.degrees == (3, 3, 5, 5, 4, 4)
    assert halved.n_points == 2 * mesh.n_points
