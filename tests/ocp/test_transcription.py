"""The transcription's NLP: its size and sparsity, and its derivatives against CasADi's AD."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import ocp_cases as cases
import pytest

from flexmotion import ocp
from flexmotion.errors import ConfigError
from flexmotion.ocp.solve import initial_guess
from flexmotion.ocp.transcription import transcribe

MESH = ocp.Mesh.from_breakpoints([0.0, 0.3, 0.55, 1.0], [4, 6, 5])


def _with_path_and_parameter(*, implicit: bool) -> ocp.Problem:
    """Bryson–Denham-like problem with a nonlinear path constraint and a static parameter,
    so that every kind of row and the t0/tf/p columns appear."""
    base = cases.bryson_denham()
    return ocp.Problem(
        states=base.states,
        controls=base.controls,
        parameters=[ocp.Variable("k", lower=0.5, upper=2.0, guess=1.0)],
        dynamics=ocp.Implicit(_scaled_residual) if implicit else ocp.Explicit(_scaled_rhs),
        final_time=ocp.FreeTime(lower=0.5, upper=3.0, guess=1.0),
        initial_state=base.initial_state,
        final_state=base.final_state,
        path_constraints=[ocp.PathConstraint("push", _push, lower=-2.5, upper=2.5)],
        objective=ocp.Objective(lagrange=_effort, mayer=_mayer),
    )


def _scaled_rhs(x, u, t, p):
    return ca.vertcat(x[1], p[0] * u[0] + 0.1 * ca.sin(x[0]) * t)


def _scaled_residual(x, xd, u, t, p):
    implicit_v = (1 + x[0] ** 2) * (xd[1] - p[0] * u[0] - 0.1 * ca.sin(x[0]) * t)
    return ca.vertcat(xd[0] - x[1], implicit_v)


def _push(x, u, t, p):
    return u[0] * (1 + 0.1 * x[1] ** 2)


def _effort(x, u, t, p):
    return 0.5 * u[0] ** 2 + 0.1 * x[0] * x[1] * t


def _mayer(x0, xf, t0, tf, p):
    return tf**2 + (p[0] - 1) ** 2


def _built(problem, mesh, state_derivatives="auto"):
    guess = initial_guess(problem, mesh)
    return transcribe(problem, mesh, guess=guess, state_derivatives=state_derivatives)


# (implicit, state_derivatives) of the three NLP layouts
FORMS = [(False, "eliminated"), (False, "lifted"), (True, "auto")]


def _linear_rhs(x, u, t, p):
    return ca.vertcat(x[1], p[0] * u[0] + 0.1 * ca.sin(u[0]) * t)


def test_eliminated_state_derivatives_leave_the_radau_defects():
    # Radau defects with f at the points: w = (t0, tf, p, X at the nodes, U at the points),
    # g = n_x defect rows + path rows per point (+ boundary rows); lifting adds V and n_x rows.
    problem = _with_path_and_parameter(implicit=False)
    tr = _built(problem, MESH, "eliminated")
    n_w = 2 + 1 + problem.n_x * MESH.n_nodes + problem.n_u * MESH.n_points
    assert tr.nlp["x"].numel() == n_w and tr.layout.size == n_w
    assert tr.nlp["g"].numel() == (problem.n_x + 1) * MESH.n_points
    for lifted in (_built(problem, MESH, "lifted"),
                   _built(_with_path_and_parameter(implicit=True), MESH)):
        assert lifted.nlp["x"].numel() == n_w + problem.n_x * MESH.n_points
        assert lifted.nlp["g"].numel() == (2 * problem.n_x + 1) * MESH.n_points


def test_auto_lifts_only_dynamics_nonlinear_in_the_states():
    nonlinear = _with_path_and_parameter(implicit=False)  # sin(x0) in f
    linear = dataclasses.replace(nonlinear, dynamics=ocp.Explicit(_linear_rhs))  # sin(u) only
    assert _built(nonlinear, MESH).layout.lifted
    assert not _built(linear, MESH).layout.lifted
    assert _built(_with_path_and_parameter(implicit=True), MESH).layout.lifted
    with pytest.raises(ConfigError, match="state_derivatives"):
        _built(_with_path_and_parameter(implicit=True), MESH, "eliminated")
    with pytest.raises(ConfigError, match="state_derivatives"):
        _built(linear, MESH, "lift")


def test_the_hessian_couples_only_variables_of_one_point():
    # Each nonlinear term depends on one point's X, U (and V) plus t0, tf, p; X·Dᵀ is linear.
    # The shared interval end node belongs to no point's nonlinear terms except its own.
    for implicit, form in FORMS:
        tr = _built(_with_path_and_parameter(implicit=implicit), MESH, form)
        lay = tr.layout
        owner = np.full(lay.size, -1)  # collocation point of each entry; -1 = t0, tf, p
        for name in ("x", "v", "u"):
            idx = lay.index(name)
            cols = min(idx.shape[1], lay.n_points)
            owner[idx[:, :cols]] = np.arange(cols)[None, :]
        owner[lay.index("x")[:, -1]] = lay.n_points  # the final node: in no point's terms
        rows, cols = tr.options["hess_lag"].sparsity_out(0).get_triplet()
        a, b = owner[np.array(rows)], owner[np.array(cols)]
        shared = (a == -1) | (b == -1)
        assert np.all(shared | (a == b)), "Hessian entry across points"
        assert not np.any(a == lay.n_points) and not np.any(b == lay.n_points)


@pytest.mark.parametrize(("implicit", "form"), FORMS)
def test_structured_derivatives_equal_casadi_ad(implicit, form):
    # grad f, jac g and the Lagrangian Hessian (upper triangle) of the structured path against
    # CasADi's AD of the same NLP, at a random primal-dual point.
    problem = _with_path_and_parameter(implicit=implicit)
    tr = _built(problem, MESH, form)
    rng = np.random.default_rng(5)
    w0 = rng.uniform(0.2, 1.0, tr.nlp["x"].numel())
    lf0, lg0 = 0.7, rng.normal(size=tr.nlp["g"].numel())
    cases.assert_structured_derivatives_equal_ad(tr, w0, lf0, lg0)


def test_the_three_layouts_of_one_problem_give_one_solution():
    # The same dynamics written ẋ = f (Radau defects, or V lifted) and (1 + x²)(ẋ − f) = 0:
    # same optimum, path multipliers and costates (the costates come from the collocation
    # rows' multipliers in every layout).
    a, *others = (
        ocp.solve(_with_path_and_parameter(implicit=implicit), MESH, tolerance=1e-10,
                  reuse=False, state_derivatives=form)
        for implicit, form in FORMS
    )
    for b in others:
        assert a.success and b.success
        assert a.objective == pytest.approx(b.objective, rel=1e-9)
        assert np.allclose(a.x, b.x, atol=1e-7) and np.allclose(a.p, b.p, atol=1e-7)
        assert np.allclose(a.costates, b.costates, atol=1e-6)
        assert np.allclose(a.path_multipliers, b.path_multipliers, atol=1e-6)
