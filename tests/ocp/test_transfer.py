"""The primal-dual transfer between meshes (flexmotion.ocp.transfer) and its warm start.

References: on the same mesh the transfer must give back the solution itself (identity); on a
refined mesh the warm start must reach the optimum a cold solve of the same NLP reaches, and
the interpolated multipliers must approximate the ones that NLP ends with (a second solve).
"""

from __future__ import annotations

import numpy as np
import ocp_cases as cases
import pytest

from flexmotion import ocp
from flexmotion.errors import ConfigError
from flexmotion.ocp.transfer import shared_intervals, transfer

TOL = 1e-10


def _w0(solver, problem, solution):
    """The scaled primal guess a primal warm start would use (the transfer's input)."""
    from flexmotion.ocp.solve import initial_guess
    from flexmotion.ocp.transcription import _guess_derivative

    tr = solver.transcription
    g = initial_guess(problem, solver.mesh, solution)
    v0 = _guess_derivative(solver.mesh, g["x"], g["tf"] - g["t0"])
    return tr.layout.pack(g["t0"], g["tf"], g["p"], g["x"], v0, g["u"]) / tr.scales.variables(
        tr.layout)


def _split(mesh: ocp.Mesh, k: int) -> ocp.Mesh:
    """``mesh`` with interval k cut in two halves of the same degree."""
    b = mesh.breakpoints
    points = [*b[:k + 1], 0.5 * (b[k] + b[k + 1]), *b[k + 1:]]
    degrees = [*mesh.degrees[:k], mesh.degrees[k], mesh.degrees[k], *mesh.degrees[k + 1:]]
    return ocp.Mesh.from_breakpoints(points, degrees)


def test_shared_intervals_match_ends_and_degree():
    old = ocp.Mesh.uniform(4, 5)
    new = ocp.Mesh.from_breakpoints([0, 0.25, 0.375, 0.5, 0.75, 1.0], [5, 5, 5, 6, 5])
    assert shared_intervals(old, new).tolist() == [0, -1, -1, -1, 3]
    assert shared_intervals(old, old).tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("implicit", [False, True])
def test_same_mesh_transfer_is_the_solution_itself(implicit):
    problem = cases.brachistochrone(implicit=implicit)
    solver = ocp.Solver(problem, ocp.Mesh.uniform(4, 6), tolerance=TOL)
    solution = solver.solve()
    assert solution.success
    w0, lam_x, lam_g, shared = transfer(solution.warm_start, solution.mesh,
                                        solver.transcription, _w0(solver, problem, solution))
    _, w, z, lam = solution.warm_start
    assert shared == 1.0
    np.testing.assert_allclose(w0, w, rtol=0, atol=1e-12 * np.max(np.abs(w)))
    np.testing.assert_allclose(lam_x, z, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(z))))
    np.testing.assert_allclose(lam_g, lam, rtol=0, atol=1e-12 * np.max(np.abs(lam)))


def test_refined_mesh_warm_start_reaches_the_cold_optimum_in_fewer_iterations():
    problem = cases.bryson_denham()  # the x ≤ ℓ arc: active bounds with their multipliers
    coarse = ocp.Solver(problem, ocp.Mesh.uniform(6, 5), tolerance=TOL).solve()
    assert coarse.success
    mesh = _split(coarse.mesh, 2)  # one interval of six changes
    solver = ocp.Solver(problem, mesh, tolerance=TOL)
    cold = solver.solve(problem, guess=coarse)
    warm = solver.solve(problem, guess=coarse, multipliers=True)
    assert cold.success and warm.success
    assert warm.objective == pytest.approx(cold.objective, rel=1e-8)
    # Off the x ≤ ℓ arc the states agree to the NLP tolerance; on it v ≈ 0 sits within the
    # barrier's residual of its bound (~1e-6 apart for the two final barrier parameters).
    np.testing.assert_allclose(warm.x, cold.x, rtol=0, atol=1e-5)
    assert warm.iterations < cold.iterations
    # The shared intervals start at the coarse solution's values exactly.
    w0, *_ = transfer(coarse.warm_start, coarse.mesh, solver.transcription,
                      _w0(solver, problem, coarse))
    x0 = solver.transcription.layout.unpack(w0 * solver.transcription.scales.variables(
        solver.transcription.layout))["x"]
    for k in (0, 1, 4, 5, 6):  # intervals 0, 1 and 3..5 of the coarse mesh
        j = k if k < 2 else k - 1
        nodes, old_nodes = mesh.interval_nodes(k), coarse.mesh.interval_nodes(j)
        np.testing.assert_array_equal(x0[:, nodes], coarse.x[:, old_nodes])


def test_interpolated_multipliers_approximate_the_refined_nlps_own():
    problem = cases.linear_quadratic()
    coarse = ocp.Solver(problem, ocp.Mesh.uniform(4, 6), tolerance=TOL).solve()
    mesh = _split(_split(coarse.mesh, 3), 1)  # two intervals change
    solver = ocp.Solver(problem, mesh, tolerance=TOL)
    fine = solver.solve(problem, guess=coarse)
    _, lam_g, _ = transfer(coarse.warm_start, coarse.mesh, solver.transcription,
                           _w0(solver, problem, coarse))[1:]
    predicted = solver.transcription.point_rows(lam_g)
    actual = solver.transcription.point_rows(fine.warm_start[3])
    # The defect multipliers are LGR-weighted costates (smooth in an LQ problem): the
    # interpolated densities must land within 1 % of the refined NLP's own (0.3 % measured).
    scale = np.max(np.abs(actual[:2]))
    assert np.max(np.abs(predicted[:2] - actual[:2])) < 0.01 * scale


def test_transfer_refuses_another_problem_structure():
    a = ocp.Solver(cases.brachistochrone(), ocp.Mesh.uniform(3, 4), tolerance=1e-6)
    b = ocp.Solver(cases.brachistochrone(implicit=True), ocp.Mesh.uniform(3, 4), tolerance=1e-6)
    solution = a.solve()
    with pytest.raises(ConfigError, match="another structure"):
        transfer(solution.warm_start, solution.mesh, b.transcription,
                 np.zeros(b.transcription.layout.size))
