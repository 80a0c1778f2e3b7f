"""Path-row screening (flexmotion.ocp.screening) against a closed form and the full NLP.

The problem: the minimum-time double integrator, rest to rest over d = 1 with |u| ≤ 1, and
path rows v ≤ v_max (active on the coasting arc when v_max < sqrt(d)) and x ≥ −1 (never
active). Its optimum is bang–coast–bang, t_f = d/v_max + v_max (switches at v_max and
d/v_max); with v_max = 0.5 they fall at 1/5 and 4/5 of t_f, on the breakpoints of every
uniform mesh of 5·k intervals, so collocation is exact there and t_f is known to the NLP's
tolerance.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from flexmotion import ocp
from flexmotion.errors import ConfigError

TOL = 1e-9  # IPOPT tolerance of these solves
DISTANCE = 1.0
SLOW, FREE = 0.5, 10.0  # v_max: active, and never reached (the optimum is then 2·sqrt(d))
MARGIN = 0.1


def _dynamics(x, u, t, p):
    return ca.vertcat(x[1], u[0])


def _rows(x, u, t, p):
    return ca.vertcat(x[1], x[0])  # v ≤ v_max, x ≥ −1


def problem(v_max: float) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x"), ocp.Variable("v")],
        controls=[ocp.Variable("u", lower=-1, upper=1)],
        dynamics=ocp.Explicit(_dynamics),
        final_time=ocp.FreeTime(lower=0.5, upper=10, guess=2.5),
        initial_state={"x": 0.0, "v": 0.0},
        final_state={"x": DISTANCE, "v": 0.0},
        path_constraints=[ocp.PathConstraint("limits", _rows, [-math.inf, -1.0],
                                             [v_max, math.inf], scale=[1.0, 1.0])],
        objective=ocp.MinimumTime(),
    )


def exact_final_time(v_max: float) -> float:
    return DISTANCE / v_max + v_max if v_max < math.sqrt(DISTANCE) else 2 * math.sqrt(DISTANCE)


COARSE, FINE = ocp.Mesh.uniform(5, 3), ocp.Mesh.uniform(10, 4)


def test_screened_solve_keeps_the_optimum_with_fewer_rows():
    slow = problem(SLOW)
    coarse = ocp.Solver(slow, COARSE, tolerance=TOL).solve()
    full = ocp.Solver(slow, FINE, guess=coarse, tolerance=TOL)
    screened = ocp.Solver(slow, FINE, guess=coarse, tolerance=TOL, path_screening=MARGIN)
    assert full.screen is None
    rows = full.transcription.nlp["g"].numel()
    # every x ≥ −1 row is dropped, and the v rows on most of the accelerating arcs
    assert screened.screen.n_kept < rows - FINE.n_points
    a, b = full.solve(guess=coarse), screened.solve(guess=coarse)
    assert a.success and b.success
    assert a.final_time == pytest.approx(exact_final_time(SLOW), abs=1e-6)
    assert b.final_time == pytest.approx(a.final_time, abs=10 * TOL)
    assert np.max(b.x[1]) <= SLOW + 1e-8
    # the multipliers come back in the full layout: zero on the dropped x ≥ −1 rows, the
    # full NLP's on the coasting arc's v rows (to 1 % of their peak: at the arc's entry
    # point the two barrier paths end on slightly different multipliers)
    assert not np.any(b.path_multipliers[1])
    peak = np.max(np.abs(a.path_multipliers[0]))
    np.testing.assert_allclose(b.path_multipliers[0], a.path_multipliers[0], atol=0.01 * peak)


def test_a_dropped_row_that_becomes_active_is_added_back():
    # screened at a solution where v ≤ v_max is far from its bound everywhere ...
    free = problem(FREE)
    coarse = ocp.Solver(free, COARSE, tolerance=TOL).solve()
    solver = ocp.Solver(free, FINE, guess=coarse, tolerance=TOL, path_screening=MARGIN)
    v_rows = solver.screen.keep[: solver.transcription.n_phi * FINE.n_points].reshape(
        FINE.n_points, -1)[:, solver.transcription.layout.n_x]
    assert not v_rows.any()
    # ... then solved with a bound that the first screened solve violates (t_f = 2, v = 1)
    solution = solver.solve(problem(SLOW), guess=coarse)
    assert solution.success
    assert solution.final_time == pytest.approx(exact_final_time(SLOW), abs=1e-6)
    assert np.max(solution.x[1]) <= SLOW + 1e-8
    assert solver.screen.n_kept > FINE.n_points * solver.transcription.layout.n_x


def test_without_a_solution_as_guess_every_row_stays():
    solver = ocp.Solver(problem(SLOW), COARSE, tolerance=TOL, path_screening=MARGIN)
    assert solver.screen is None


@pytest.mark.parametrize("margin", [0.0, -0.1, math.nan, math.inf, True, "0.1"])
def test_bad_margin_is_one_line_config_error(margin):
    with pytest.raises(ConfigError, match="path_screening"):
        ocp.SolverOptions(path_screening=margin)
