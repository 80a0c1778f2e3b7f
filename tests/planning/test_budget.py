"""A move's CPU budget: a plan that runs out ends with a one-line reason, not by a kill."""

from __future__ import annotations

import math

import pytest

from flexmotion.errors import ConfigError
from flexmotion.planning import MeshOptions, Move, ObjectiveOptions, Planner
from flexmotion.planning.deadline import Deadline
from flexmotion.planning.diagnose import plan_with_retries
from flexmotion.robots import reference_parameters

Y0 = 0.1875 / math.sqrt(3)
PAPER_MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))


def _planner(**options) -> Planner:
    params, limits = reference_parameters()
    return Planner(params, limits,
                   objective=ObjectiveOptions(kind="torque_rate", duration=0.1),
                   mesh=MeshOptions(intervals=3, degree=6, refine=True, max_iterations=4),
                   **options)


def test_a_spent_budget_stops_the_first_solve_with_a_reason():
    planner = _planner(cpu_budget=1e-9)
    result = plan_with_retries(planner, PAPER_MOVE)
    assert not result.success and result.status == "User_Requested_Stop"
    assert len(result.mesh_history) == 1  # no retry, no refinement after the stop
    assert result.failure_reason() == ("stopped: the move's CPU budget (1e-09 s) ran out on "
                                       "the 18-point mesh")


def test_a_budget_spent_during_refinement_keeps_the_last_mesh_and_says_so():
    planner = _planner()

    def clock_runs_out(line: str) -> None:
        # After the first refined mesh's estimate: as if the budget were spent now.
        if line.startswith("mesh 1:"):
            planner._deadline = Deadline(cpu=-math.inf)

    result = planner.plan(PAPER_MOVE, progress=clock_runs_out)
    kinds = [row["status"] for row in result.mesh_history]
    assert kinds[-1] == "User_Requested_Stop" and kinds[:-1] == ["Solve_Succeeded"] * 2
    assert result.refinement == "nlp_failure"
    assert result.solution.mesh.n_points == result.mesh_history[1]["points"]
    if not result.success:
        assert "CPU budget" in result.failure_reason()
    # Solves after the plan are not stopped by its budget.
    assert planner.plan(PAPER_MOVE, refine=False, verify=False).nlp_success


@pytest.mark.parametrize("bad", [0.0, -1.0, "10", None])
def test_the_budget_must_be_positive_seconds(bad):
    params, limits = reference_parameters()
    with pytest.raises(ConfigError, match="cpu_budget"):
        Planner(params, limits, cpu_budget=bad)


def test_a_passed_wall_deadline_stops_the_plan_and_is_named():
    planner = _planner()
    result = planner.plan(PAPER_MOVE, deadline=Deadline(wall=-math.inf))
    assert result.status == "User_Requested_Stop"
    assert result.failure_reason() == ("stopped: the move's wall-time limit ran out on the "
                                       "18-point mesh")


class _Verdict:
    """A verification's outcome as the back-off reads it: passed, pose error, excesses."""

    def __init__(self, passed: bool, dy: float) -> None:
        self.passed, self.pose_error, self._dy = passed, 0.0, dy

    def worst_excess(self) -> dict:
        return {"dy": self._dy}

    def failures(self) -> list:
        return [] if self.passed else [f"dy {100 * self._dy:+.2f} %"]


def test_back_off_ends_at_the_first_verified_plan(monkeypatch):
    from flexmotion.planning import backoff

    # Over by 0.3 %: back off; then verified but 0.07 % over (above the 0.05 % trigger,
    # which would start another round), then verified and slack.
    verdicts = iter([_Verdict(False, 3e-3), _Verdict(True, 7e-4), _Verdict(True, -9e-4)])
    monkeypatch.setattr(Planner, "_verify", lambda self, run, solution: next(verdicts))
    params, limits = reference_parameters()
    planner = Planner(params, limits,
                      objective=ObjectiveOptions(kind="torque_rate", duration=0.1),
                      mesh=MeshOptions(intervals=3, degree=6, refine=False))
    result = planner.plan(PAPER_MOVE)
    assert [row["kind"] for row in result.mesh_history].count("back-off") == 1
    assert result.success
    assert result.backoff == {"dy": pytest.approx(1.0 / (1.0 + 3e-3 + backoff.MARGIN))}
