"""Kinematics with deflection: docs/model.md §1, §3, §6 numbers, round trips, errors."""

import math

import casadi as ca
import numpy as np
import pytest

from flexmotion.errors import ConfigError, ModelError, SingularityError, WorkspaceError
from flexmotion.robots import Robot3RRR, reference_parameters

START = np.array([0.1875, 0.1875 / math.sqrt(3.0), 0.0])  # docs/model.md §6, in m


@pytest.fixture(scope="module")
def params():
    return reference_parameters()[0]


@pytest.fixture(scope="module")
def robot(params):
    return Robot3RRR(params)


@pytest.fixture(scope="module")
def robot3(params):
    return Robot3RRR(params, modes=3)


def _workspace_samples(rng, count):
    """Poses within ±25 mm, ±0.2 rad of the start pose (all reachable for the reference)."""
    return START[:, None] + rng.uniform(-1, 1, (3, count)) * np.array([[0.025], [0.025], [0.2]])


def test_start_pose_numbers(robot, params):
    geo = robot.geometry
    vertices = START[:2] + geo.offsets
    d = np.linalg.norm(vertices - geo.base, axis=1)
    np.testing.assert_allclose(d, (params.base_side - params.platform_side) / math.sqrt(3))
    np.testing.assert_allclose(d, 0.158771, atol=5e-7)
    theta = robot.inverse_kinematics(START)
    np.testing.assert_allclose(np.degrees(theta), [96.614, 216.614, -23.386], atol=5e-4)
    a1 = geo.base[0] + params.active_length * np.array([np.cos(theta[0]), np.sin(theta[0])])
    # docs/model.md quotes A_1 = (−0.0231, 0.1987) m; l1·cos(96.6137°) = −0.023035, so its x is
    # rounded one unit off in the last digit: compare to a tenth of a millimetre.
    np.testing.assert_allclose(a1, [-0.0231, 0.1987], atol=1e-4)
    # The elbow closes the chain: |B_1 − A_1| = l2, and lies left of O_1 → B_1 ("+" branch).
    assert np.linalg.norm(vertices[0] - a1) == pytest.approx(params.passive_length)
    ob, oa = vertices[0] - geo.base[0], a1 - geo.base[0]
    assert ob[0] * oa[1] - ob[1] * oa[0] > 0


def test_theta_jacobian_reference_row(robot, params):
    jac = np.asarray(robot.theta_jacobian(robot.coordinates(START)))
    np.testing.assert_allclose(
        jac[0], [-5.508027, 4.092667, -0.363636, -0.066667, 0.0, 0.0], atol=5e-6
    )
    np.testing.assert_allclose(np.diag(jac[:, 3:]), -params.active_length / 3, rtol=1e-12)


def test_elastic_displacement_map(robot):
    jac = np.asarray(robot.theta_jacobian(robot.coordinates(START)))
    deta_dm = -np.linalg.solve(jac[:, :3], jac[:, 3:])
    np.testing.assert_allclose(deta_dm[:, 0], [-5.1988e-3, 3.8629e-3, -0.061111], atol=5e-7)
    # elastic_displacement is the same map applied to m (first order: small m).
    m = np.array([1e-6, -2e-6, 0.5e-6])
    delta = np.asarray(robot.elastic_displacement(robot.coordinates(START, m))).ravel()
    np.testing.assert_allclose(delta, deta_dm @ m, rtol=1e-5, atol=1e-15)


def test_elastic_displacement_is_the_fixed_motor_pose_change(robot):
    """Δη to first order equals FK(θ(η0), m) − η0, found by Newton (a second method)."""
    theta0 = robot.inverse_kinematics(START)
    m = np.array([1e-4, -2e-4, 1.5e-4])
    eta = robot.forward_kinematics(theta0, m=m, guess=START)
    delta = np.asarray(robot.elastic_displacement(robot.coordinates(START, m))).ravel()
    np.testing.assert_allclose(eta - START, delta, rtol=2e-3, atol=1e-12)


@pytest.mark.parametrize("name", ["robot", "robot3"])
def test_theta_jacobian_against_finite_differences(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(1)
    step = 1e-6
    for eta in _workspace_samples(rng, 5).T:
        q = robot.coordinates(eta, rng.uniform(-0.5, 0.5, robot.nq - 3))
        jac = np.asarray(robot.theta_jacobian(q))
        fd = np.empty_like(jac)
        for j in range(robot.nq):
            e = np.zeros(robot.nq)
            e[j] = step
            fd[:, j] = (np.asarray(robot.theta(q + e)) - np.asarray(robot.theta(q - e))).ravel()
        np.testing.assert_allclose(jac, fd / (2 * step), atol=1e-7 * np.abs(jac).max())


def test_tip_deflection_moves_the_elbow(robot, params):
    """The deflected chain still closes: |B_i − A_i(θ, m)| = l2 with δ_i = m_i·l1²/3."""
    m = np.array([0.3, -0.2, 0.1])
    q = robot.coordinates(START, m)
    theta = np.asarray(robot.theta(q)).ravel()
    delta = m * params.active_length**2 / 3
    geo = robot.geometry
    for i in range(3):
        e = np.array([np.cos(theta[i]), np.sin(theta[i])])
        n = np.array([-np.sin(theta[i]), np.cos(theta[i])])
        elbow = geo.base[i] + params.active_length * e + delta[i] * n
        vertex = START[:2] + geo.offsets[i]
        assert np.linalg.norm(vertex - elbow) == pytest.approx(params.passive_length, rel=1e-12)


@pytest.mark.parametrize("modes", [1, 2])
def test_foreshortened_elbow_closes_the_chain(params, modes):
    """With foreshortening the chain closes at A_i = O_i + (l1 − u_i)·e + δ_i·n, u_i the
    arc-length deficit ½∫(w′)² dx of the deflected link computed here from w by quadrature;
    the forward kinematics inverts it; a wrong sign or factor in u breaks |B_i − A_i| = l2."""
    robot = Robot3RRR(params, modes=modes, foreshortening=True)
    l1 = params.active_length
    m = np.array([0.5, -0.4, 0.3] * modes) / np.repeat(np.arange(1, modes + 1), 3)
    q = robot.coordinates(START, m)
    theta = np.asarray(robot.theta(q)).ravel()
    nodes, weights = np.polynomial.legendre.leggauss(12)
    xi, w = (nodes + 1) / 2, weights / 2
    for i in range(3):
        mi = m[i::3]
        slope = sum(mi[k] * robot.shapes.deflection[k].deriv()(xi) for k in range(modes)) * l1
        u = 0.5 * l1 * np.sum(w * slope**2)
        delta = l1**2 * sum(mi[k] * robot.shapes.deflection[k](1.0) for k in range(modes))
        assert u > 1e-6  # a real shortening (≥ 1 µm), not rounding
        e = np.array([np.cos(theta[i]), np.sin(theta[i])])
        n = np.array([-np.sin(theta[i]), np.cos(theta[i])])
        elbow = robot.geometry.base[i] + (l1 - u) * e + delta * n
        vertex = START[:2] + robot.geometry.offsets[i]
        assert np.linalg.norm(vertex - elbow) == pytest.approx(params.passive_length, rel=1e-12)
    np.testing.assert_allclose(robot.forward_kinematics(theta, m=m), START, atol=1e-12)
    # Δη: the pose change at fixed motor angles, to first order, still the map of the model.
    theta_fixed = robot.inverse_kinematics(START)
    small = 1e-4 * m
    moved = robot.forward_kinematics(theta_fixed, m=small)
    predicted = np.asarray(robot.elastic_displacement(robot.coordinates(START, small))).ravel()
    np.testing.assert_allclose(moved - START, predicted, atol=1e-4 * np.abs(predicted).max())


@pytest.mark.parametrize("name", ["robot", "robot3"])
def test_forward_inverse_round_trip(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(2)
    etas = _workspace_samples(rng, 12)
    ms = rng.uniform(-0.3, 0.3, (robot.nq - 3, 12))
    thetas = robot.inverse_kinematics(etas, ms)
    assert thetas.shape == (3, 12)
    for k in range(12):
        eta = robot.forward_kinematics(thetas[:, k], m=ms[:, k])
        np.testing.assert_allclose(eta, etas[:, k], atol=1e-11)


def test_theta_is_not_wrapped_and_continuous(robot):
    phis = np.linspace(-0.3, 0.3, 61)
    etas = np.vstack([np.full_like(phis, START[0]), np.full_like(phis, START[1]), phis])
    theta = robot.inverse_kinematics(etas)
    assert np.all(np.abs(np.diff(theta, axis=1)) < 0.05)
    assert np.all(theta[1] > np.pi / 2)  # θ_2 near 216.6°, not −143.4°


def test_unreachable_pose_names_the_chain(robot):
    below = np.array([0.1875, -0.2, 0.0])  # only chain 3 (top base joint) is too far
    with pytest.raises(WorkspaceError, match=r"chain 3 cannot close.*arccos argument"):
        robot.inverse_kinematics(below)
    with pytest.raises(WorkspaceError, match="chain 3"):
        robot.check_pose(below)
    # In a batch the offending column's chain is reported.
    batch = np.column_stack([START, below])
    with pytest.raises(WorkspaceError, match="chain 3"):
        robot.inverse_kinematics(batch)


def test_rigid_variant_checks_poses_like_the_flexible_one(robot, params):
    rigid = Robot3RRR(params, rigid=True)
    np.testing.assert_allclose(rigid.inverse_kinematics(START), robot.inverse_kinematics(START),
                               atol=1e-14)
    assert rigid.singularity_measure(START) == pytest.approx(robot.singularity_measure(START))
    rigid.check_pose(START)
    with pytest.raises(WorkspaceError, match="chain 3"):
        rigid.check_pose(np.array([0.1875, -0.2, 0.0]))


def test_singularity_measure_and_error(robot, params):
    assert 0.3 < robot.singularity_measure(START) <= 1.0
    # Chain 1 folded: B_1 almost on O_1, the passive rod lies back along the active link.
    geo = robot.geometry
    direction = -geo.offsets[0] / np.linalg.norm(geo.offsets[0])
    folded = np.array([*(geo.base[0] + (np.linalg.norm(geo.offsets[0]) + 1e-7) * direction), 0])
    assert robot.singularity_measure(folded) < 1e-4
    with pytest.raises(SingularityError, match="singularity"):
        robot.check_pose(folded)
    robot.check_pose(START)  # no error at the start pose


def _rod_concurrency(robot, eta):
    """det[n_i, n_i·B_i]/l2³: zero iff the three passive-rod lines meet in a point (or are
    parallel), the classical parallel singularity of a 3RRR, computed from the geometry."""
    geo = robot.geometry
    theta = robot.inverse_kinematics(eta)
    c, s = np.cos(eta[2]), np.sin(eta[2])
    vertices = eta[:2] + geo.offsets @ np.array([[c, s], [-s, c]])
    elbows = geo.base + geo.l1 * np.column_stack([np.cos(theta), np.sin(theta)])
    u = vertices - elbows
    normals = np.column_stack([-u[:, 1], u[:, 0]])
    return np.linalg.det(np.column_stack([normals, np.sum(normals * vertices, axis=1)])) / (
        geo.l2**3
    )


def test_parallel_singularity_is_found_where_the_rods_are_concurrent(robot):
    from scipy.optimize import minimize_scalar

    centre = robot.geometry.home_pose
    found = minimize_scalar(lambda phi: robot.singularity_measure(centre + [0, 0, phi]),
                            bracket=(-0.9, -0.85, -0.8), tol=1e-12)
    singular = centre + [0, 0, found.x]
    assert found.fun < 1e-8
    assert abs(_rod_concurrency(robot, singular)) < 1e-8
    assert abs(_rod_concurrency(robot, START)) > 0.1
    with pytest.raises(SingularityError):
        robot.check_pose(singular)


def test_forward_kinematics_errors(robot):
    theta = robot.inverse_kinematics(START)
    with pytest.raises(ModelError):  # a guess in another assembly mode, or no convergence
        robot.forward_kinematics(theta + np.array([2.0, -2.0, 2.0]))
    with pytest.raises(ConfigError, match="theta"):
        robot.forward_kinematics([0.0, 1.0])
    with pytest.raises(ConfigError, match="eta"):
        robot.inverse_kinematics([0.1, np.nan, 0.0])
    with pytest.raises(ConfigError, match="m must"):
        robot.coordinates(START, [0.0])


def test_mapped_evaluation_matches_pointwise(robot):
    rng = np.random.default_rng(3)
    q = np.vstack([_workspace_samples(rng, 60), rng.uniform(-0.3, 0.3, (3, 60))])
    mapped = np.asarray(robot.theta.map(60)(q))
    pointwise = np.column_stack([np.asarray(robot.theta(c)).ravel() for c in q.T])
    np.testing.assert_array_equal(mapped, pointwise)


def test_pose_and_flex_rows_invert_coordinates(robot3):
    """pose_of / flex_of take q apart as coordinates() assembles it, on one q and on columns."""
    m = np.arange(1.0, robot3.nq - 2.0) * 1e-3
    q = robot3.coordinates(START, m)
    np.testing.assert_array_equal(robot3.pose_of(q), START)
    np.testing.assert_array_equal(robot3.flex_of(q), m)
    columns = np.stack([q, 2.0 * q], axis=1)
    np.testing.assert_array_equal(robot3.flex_of(columns)[:, 1], 2.0 * m)
    # The animation's tip deflections from these rows are the model's own δ_i.
    from flexmotion.report.animation import _tip_deflections

    model = np.asarray(robot3._tip_deflections(ca.DM(q))).ravel()
    np.testing.assert_allclose(_tip_deflections(robot3, q[:, None])[:, 0], model, rtol=1e-14)
