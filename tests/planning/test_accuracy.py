"""The robot's mesh error (planning/accuracy.py) and the planner's refinement driven by it.

References: the forward simulation of the robot's equations of motion by ``solve_ivp`` (a
second method for the between-node error), and the GPOPS-II estimate on the NLP's own
integrator chain (which cannot see the equations of motion, only q̇ = v).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexmotion.ocp import error as mesh_error
from flexmotion.ocp.refine import estimate_solution_errors
from flexmotion.planning import MeshOptions, Move, ObjectiveOptions, Planner
from flexmotion.planning.accuracy import DynamicsError, driving_errors
from flexmotion.planning.problem import PointToPoint
from flexmotion.robots import reference_parameters

Y0 = 0.1875 / math.sqrt(3)
PAPER_MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))


@pytest.fixture(scope="module")
def coarse():
    """The paper's case on its 6 × 10 mesh, not refined."""
    params, limits = reference_parameters()
    planner = Planner(params, limits, mesh=MeshOptions(refine=False))
    return planner, planner.plan(PAPER_MOVE, verify=False)


def test_the_dynamics_error_sees_what_the_integrator_chain_hides(coarse):
    planner, result = coarse
    solution = result.solution
    errors = DynamicsError(planner.problem_builder)(PAPER_MOVE, planner.limits, solution,
                                                    tolerance=1e-6)
    names = [v.name for v in solution.problem.states]
    flex_rates = [names.index(n) for n in ("m1d", "m2d", "m3d")]
    # The NLP's own dynamics are v̇ = a (a a control): exact for polynomials, blind to M q̈.
    chain = estimate_solution_errors(solution, tolerance=1e-6)
    assert np.max(chain.collocation[:, flex_rates]) < 1e-10
    ours = np.max(errors.collocation[:, flex_rates])
    assert ours > 1e-4  # under-resolved on 6 × 10: the torque rate switches between nodes
    # Second method: integrate M(q)·q̈ = rhs forward from each interval's start (solve_ivp).
    implicit = PointToPoint(planner.robot, planner.limits, planner.objective,
                            formulation="implicit").problem(PAPER_MOVE, duration=result.t_f)
    simulated = mesh_error.estimate_errors(implicit, solution.mesh, solution.t, solution.x,
                                           solution.u[:3], solution.p, tolerance=1e-6,
                                           simulate=True).simulation
    worst = np.max(errors.collocation, axis=1)
    assert np.max(simulated, axis=1) == pytest.approx(worst, rel=0.5)


def test_limit_overshoot_is_judged_on_its_own_tolerance(coarse):
    planner, result = coarse
    errors = DynamicsError(planner.problem_builder)(PAPER_MOVE, planner.limits, result.solution,
                                                    tolerance=1e-6)
    strict = driving_errors(errors, 1e-6, 1e-6)
    loose = driving_errors(errors, 1e-6, 1e-2)
    dynamics = np.max(errors.collocation, axis=1)
    np.testing.assert_allclose(strict, np.maximum(dynamics, errors.path))
    np.testing.assert_allclose(loose, np.maximum(dynamics, errors.path * 1e-4))
    assert np.all(loose <= strict)


@pytest.fixture(scope="module")
def refined():
    """The paper's case refined to 1e-4 (1e-6 takes ~15 s here: benchmarks/planner.py)."""
    params, limits = reference_parameters()
    planner = Planner(params, limits, mesh=MeshOptions(tolerance=1e-4, path_tolerance=1e-3))
    return planner, planner.plan(PAPER_MOVE)


def test_refinement_meets_the_dynamics_tolerance_on_the_paper_case(refined):
    planner, result = refined
    assert result.refinement == "tolerance"
    meshes = [h for h in result.mesh_history if h["kind"].startswith("mesh")]
    assert meshes[0]["max_error"] > 1e-4 >= meshes[-1]["max_error"]
    # Independent check of the final mesh: the forward simulation of the robot's equations of
    # motion from each interval's start stays within a small multiple of the tolerance.
    solution = result.solution
    implicit = PointToPoint(planner.robot, planner.limits, planner.objective,
                            formulation="implicit").problem(PAPER_MOVE, duration=result.t_f)
    simulated = mesh_error.estimate_errors(implicit, solution.mesh, solution.t, solution.x,
                                           solution.u[:3], solution.p, tolerance=1e-4,
                                           simulate=True).simulation
    assert np.max(simulated) < 3e-4
    # Resolved between nodes, the plan holds its limits (on the re-simulation and its 1 kHz
    # table) within the verification's 0.1 %; at this loose tolerance the 1 kHz table's torque
    # rate needs its bound backed off by under 1 % (0.4 % measured), costing < 0.2 % of t_f.
    assert result.verification.passed, result.verification.failures()
    assert all(f > 0.99 for f in result.backoff.values())
    assert result.t_f < 1.002 * result.t_f_at_limits
    excess = result.verification.worst_excess()
    assert max(excess["dx"], excess["dy"]) < 1e-3  # the path tolerance of the refinement
    assert excess["torque_rate"] < 1e-3


def test_smoothing_costs_little_time_and_the_rigid_bound_stays_pure(refined, coarse):
    planner, result = refined
    params, limits = reference_parameters()
    pure = Planner(params, limits, objective=ObjectiveOptions(smoothing=0.0),
                   mesh=MeshOptions(refine=False)).plan(PAPER_MOVE, verify=False)
    # The regularised optimum is slower than the pure one on the same mesh, by well under 1 %.
    smoothed = coarse[1]
    assert pure.t_f < smoothed.t_f < 1.01 * pure.t_f
    assert abs(result.t_f - smoothed.t_f) < 0.005 * smoothed.t_f
    rigid = planner.rigid_lower_bound(PAPER_MOVE)
    assert rigid.objective.torque_rate_smoothing == 0.0
    assert rigid.t_f < pure.t_f


def test_primal_dual_start_reaches_the_primal_starts_optimum(refined, monkeypatch):
    """The refined mesh that keeps most intervals starts from the last primal-dual point; the
    same refinement with every mesh started from the primal point alone (the reference) must
    end on the same mesh at the same t_f, the primal-dual start in fewer IPOPT iterations."""
    from flexmotion.planning import planner as planner_module

    _, result = refined
    starts = [h["kind"] for h in result.mesh_history]
    assert "mesh, primal-dual start" in starts
    monkeypatch.setattr(planner_module, "PRIMAL_DUAL_SHARE", None)
    params, limits = reference_parameters()
    primal = Planner(params, limits, mesh=MeshOptions(tolerance=1e-4, path_tolerance=1e-3)).plan(
        PAPER_MOVE, verify=False)
    assert [h["kind"] for h in primal.mesh_history] == ["mesh"] * len(primal.mesh_history)
    assert primal.solution.mesh == result.solution.mesh
    assert primal.t_f == pytest.approx(result.t_f_at_limits, rel=1e-6)  # 1e-7 measured
    dual = [h["iterations"] for h in result.mesh_history if h["kind"] != "back-off"]
    assert sum(dual) < sum(h["iterations"] for h in primal.mesh_history)


def test_refined_nlps_leave_far_path_rows_out_and_the_plan_holds_them_all(refined):
    """A refined mesh's NLP carries only the path inequalities near their bounds at the last
    mesh's solution (flexmotion.ocp.screening); the dropped rows are checked at the solution:
    every row of the full NLP, the dropped ones too, holds there to the NLP's tolerance."""
    import casadi as ca

    planner, result = refined
    solution = result.solution
    options = planner.nlp_options(solution.mesh)
    solver, build = planner.pool.get(solution.problem, solution.mesh, options)
    assert build == 0.0  # the plan's own Solver
    tr, screen = solver.transcription, solver.screen
    rows = tr.nlp["g"].numel()
    assert screen is not None and screen.n_kept < 0.75 * rows  # 52 % kept at 1e-6
    values = np.asarray(ca.Function("g", [tr.nlp["x"]], [tr.nlp["g"]])(
        solution.warm_start[1])).ravel()
    _, _, lbg, ubg = tr.bounds(solution.problem)
    dropped = ~screen.keep
    assert np.all(values[dropped] <= ubg[dropped] + options.tolerance)
    assert np.all(values[dropped] >= lbg[dropped] - options.tolerance)
    assert not np.any(np.asarray(solution.warm_start[3])[dropped])  # their multipliers


def test_a_planner_keeps_its_start_solver_and_a_few_refined_ones(refined):
    """Refined meshes differ from move to move; a Planner keeps the starting mesh's Solver
    (reused by every move) and only the most recently used refined ones, so memory stays
    bounded over many moves (unbounded, four refined moves took 1.2 GB)."""
    from flexmotion.planning.planner import REFINED_SOLVERS

    planner, result = refined
    other = Move(start=PAPER_MOVE.start, goal=(0.1975, Y0, 0.0))
    for move in (other, PAPER_MOVE):
        plan = planner.plan(move, verify=False)
        assert plan.nlp_success and plan.refinement == "tolerance"
        assert plan.mesh_history[0]["build_time_s"] == 0.0  # the starting mesh's Solver
        assert plan.solution.mesh in planner.pool  # the last plan's meshes are at hand
    assert planner.start_mesh in planner.pool
    assert len(planner.pool) <= 1 + REFINED_SOLVERS
