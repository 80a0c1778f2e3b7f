"""The refinement pipeline driven by the robot planner's own error estimate.

Reference: the planner's refinement loop (``Planner.plan``, which keeps its own loop), run on
the same move, mesh and options; and the robot's equations of motion re-estimated on the
final mesh by :class:`~flexmotion.planning.accuracy.DynamicsError` (the estimate, not the
NLP's integrator chain, must meet the tolerance).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from flexmotion import ocp
from flexmotion.planning import MeshOptions, Move, Planner
from flexmotion.planning.accuracy import DynamicsError, driving_errors
from flexmotion.planning.planner import PATH_SCREENING
from flexmotion.robots import reference_parameters

Y0 = 0.1875 / math.sqrt(3)
PAPER_MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))
TOLERANCE, PATH_TOLERANCE = 1e-4, 1e-3  # 1e-6 takes ~15 s here (benchmarks/planner.py)
# The planner's settings for refined meshes (planning/planner.py): degrees 4..8, aimed 10x
# below the tolerance, primal-dual starts at half the intervals shared, at most 300 IPOPT
# iterations, its refined-mesh IPOPT options and its path-row screening.
REFINED_IPOPT = {
    "mumps_pivtol": 1e-3,
    "mumps_pivot_order": 6,
    "bound_mult_init_method": "mu-based",
    "constr_mult_init_max": 0.0,
}


@pytest.fixture(scope="module")
def plans():
    params, limits = reference_parameters()
    options = MeshOptions(tolerance=TOLERANCE, path_tolerance=PATH_TOLERANCE)
    planner = Planner(params, limits, mesh=options)
    reference = planner.plan(PAPER_MOVE, verify=False)
    coarse = Planner(params, limits, mesh=MeshOptions(refine=False)).plan(PAPER_MOVE,
                                                                          verify=False)
    return planner, reference, coarse


def test_the_pipeline_refines_the_robot_as_the_planner_does(plans):
    planner, reference, coarse = plans
    dynamics = DynamicsError(planner.problem_builder)
    estimate = ocp.MeshErrorsEstimate(
        lambda solution, tolerance: dynamics(PAPER_MOVE, planner.limits, solution,
                                             tolerance=tolerance),
        driving=lambda errors, tolerance: driving_errors(errors, tolerance, PATH_TOLERANCE),
    )
    steps = []
    pipeline = ocp.RefinementPipeline(
        refinement=ocp.Refinement(tolerance=TOLERANCE, min_degree=4, max_degree=8, margin=10.0,
                                  primal_dual_share=0.5, switches=False),
        refined_options=ocp.SolverOptions(max_iterations=300, ipopt_options=REFINED_IPOPT,
                                          path_screening=PATH_SCREENING),
        estimate=estimate,
        on_step=steps.append,
    )
    problem = coarse.solution.problem
    refined = pipeline.refine(problem, coarse.solution)
    history = refined.refinement
    assert history.reason == "tolerance" and history.reason is ocp.StopReason.TOLERANCE
    # The planner's own loop on the same case: the same meshes, IPOPT iterations and t_f.
    planner_rows = [(row["intervals"], row["points"], row["iterations"])
                    for row in reference.mesh_history if row["kind"].startswith("mesh")]
    ours = [(row.intervals, row.points, row.nlp_iterations) for row in history.iterations]
    assert ours == planner_rows
    assert refined.final_time == pytest.approx(reference.t_f, rel=1e-9)
    # The hook saw every mesh, with the solves made for it (none for the handed-in start).
    assert [s.row for s in steps] == list(history.iterations)
    assert steps[0].solves == () and all(s.solves for s in steps[1:])
    # The robot's equations of motion between the nodes meet the tolerance on the final mesh.
    final = dynamics(PAPER_MOVE, planner.limits, refined, tolerance=TOLERANCE)
    assert np.max(driving_errors(final, TOLERANCE, PATH_TOLERANCE)) <= TOLERANCE
    assert np.max(final.collocation) == pytest.approx(history.final.max_error, rel=1e-9) or (
        np.max(final.path) * TOLERANCE / PATH_TOLERANCE == pytest.approx(history.final.max_error)
    )
    # Refined meshes were built with the refined options, the start with the defaults.
    built = {mesh for mesh in pipeline.pool.meshes()}
    assert coarse.solution.mesh not in built  # handed in: never built by the pool
    assert len(built) == len(history.iterations) - 1
