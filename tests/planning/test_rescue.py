"""A refined NLP that fails is rescued from the previous mesh's primal-dual point.

The failure is forced (the first primal-start solve on a refined mesh is reported as
stopped at its iteration cap, as IPOPT reports a solve that wandered off) so the test does
not depend on IPOPT's path on a hard move; the rescue's solve is real.
"""

from __future__ import annotations

import dataclasses
import math

from flexmotion.ocp import Solver
from flexmotion.planning import MeshOptions, Move, ObjectiveOptions, Planner
from flexmotion.planning import planner as planner_module
from flexmotion.robots import reference_parameters

Y0 = 0.1875 / math.sqrt(3)
PAPER_MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))
START = MeshOptions(intervals=3, degree=6, refine=True, max_iterations=2)


def _plan(monkeypatch, *, dual_fails: bool = False):
    """The smooth fixed-time move, its first refined primal-start solve (and with
    ``dual_fails`` the first primal-dual start) made to fail."""
    real, failed = Solver.solve, []

    def first_refined_fails(self, problem=None, *, guess=None, multipliers=False):
        solution = real(self, problem, guess=guess, multipliers=multipliers)
        refined = self.mesh.n_intervals != START.intervals
        if refined and ((not multipliers and not failed)
                        or (dual_fails and multipliers and len(failed) == 1)):
            failed.append(self.mesh)
            return dataclasses.replace(solution, status="Maximum_Iterations_Exceeded",
                                       success=False)
        return solution

    monkeypatch.setattr(Solver, "solve", first_refined_fails)
    params, limits = reference_parameters()
    planner = Planner(params, limits,
                      objective=ObjectiveOptions(kind="torque_rate", duration=0.1), mesh=START)
    return planner.plan(PAPER_MOVE, verify=False), failed


def test_a_failed_refined_mesh_is_solved_again_and_refinement_goes_on(monkeypatch):
    result, failed = _plan(monkeypatch)
    rows = result.mesh_history
    assert [row["status"] for row in rows[:3]] == [
        "Solve_Succeeded", "Maximum_Iterations_Exceeded", "Solve_Succeeded"]
    assert rows[2]["kind"] == "rescue" and rows[2]["points"] == failed[0].n_points
    # The plan went on refining from the rescued mesh: the plan's mesh is at least as fine.
    assert result.nlp_success
    assert result.solution.mesh.n_points >= failed[0].n_points > rows[0]["points"]
    assert rows[-1]["max_error"] < rows[0]["max_error"]


def test_without_the_rescue_the_plan_keeps_the_coarse_mesh(monkeypatch):
    monkeypatch.setattr(planner_module, "RESCUES", 0)
    result, _ = _plan(monkeypatch)
    assert result.refinement == "nlp_failure"
    assert result.solution.mesh.n_points == result.mesh_history[0]["points"]


def test_when_the_primal_dual_start_fails_too_the_kept_mesh_is_halved(monkeypatch):
    result, failed = _plan(monkeypatch, dual_fails=True)
    rows = result.mesh_history
    assert [row["kind"] for row in rows[1:4]] == ["mesh", "rescue", "rescue, halved"]
    assert rows[3]["status"] == "Solve_Succeeded"
    assert rows[3]["points"] == 2 * rows[0]["points"]  # 3 x 6 halved: 6 x 6
    assert result.nlp_success
    assert result.solution.mesh.n_points >= rows[3]["points"]
    assert rows[-1]["max_error"] < rows[0]["max_error"]
