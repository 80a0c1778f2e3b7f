"""The per-point derivative Functions shared between meshes and scales (compiled once)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import ocp_cases as cases
import pytest

from flexmotion import ocp
from flexmotion.ocp import transcription
from flexmotion.ocp.solve import Guess, initial_guess
from flexmotion.ocp.transcription import transcribe


def _rhs(x, u, t, p):
    return ca.vertcat(x[1], p[0] * u[0] + 0.2 * ca.sin(x[0]) * x[1])


def _push(x, u, t, p):
    return u[0] * (1 + 0.1 * x[1] ** 2)


def _effort(x, u, t, p):
    return 0.5 * u[0] ** 2 + 0.1 * x[0] ** 2 * t


def _problem() -> ocp.Problem:
    # No finite bounds on x, v, u: their scales come from the guess, as does t_f's and J's.
    return ocp.Problem(
        states=[ocp.Variable("x"), ocp.Variable("v")],
        controls=[ocp.Variable("u")],
        parameters=[ocp.Variable("k", lower=0.5, upper=2.0, guess=1.0)],
        dynamics=ocp.Explicit(_rhs),
        final_time=ocp.FreeTime(lower=0.2, upper=20.0, guess=1.0),
        initial_state={"x": 0.0, "v": 1.0},
        final_state={"x": 0.0, "v": -1.0},
        path_constraints=[ocp.PathConstraint("push", _push, lower=-4.0, upper=4.0)],
        objective=ocp.Objective(lagrange=_effort),
    )


@pytest.mark.parametrize("min_work", [0, 10**12], ids=["compiled", "interpreted"])
def test_second_mesh_and_scales_reuse_the_per_point_functions_and_stay_exact(
        min_work, monkeypatch):
    # Two transcriptions with other scales (time, states, objective from another guess) and
    # another mesh: the second adds nothing to the cache of per-point derivative Functions,
    # and its structured derivatives still equal CasADi's AD of its own NLP (so the scales
    # reach the shared Functions as inputs, not as constants of the first build).
    problem = _problem()
    mesh_a = ocp.Mesh.uniform(3, 4)
    mesh_b = ocp.Mesh.from_breakpoints([0.0, 0.2, 0.7, 1.0], [5, 3, 6])
    monkeypatch.setattr(transcription, "JIT_MIN_WORK", min_work)
    transcription._COMPILED.clear()
    tr_a = transcribe(problem, mesh_a, guess=initial_guess(problem, mesh_a))
    cached = len(transcription._COMPILED)
    guess_b = Guess(final_time=4.0, states=lambda t: np.vstack([3 * np.sin(t), 3 * np.cos(t)]),
                    controls=lambda t: 5 * np.cos(t))
    tr_b = transcribe(problem, mesh_b, guess=initial_guess(problem, mesh_b, guess_b))
    assert cached == 1 and len(transcription._COMPILED) == 1
    sa, sb = tr_a.scales, tr_b.scales
    assert sa.time != pytest.approx(sb.time) and sa.objective != pytest.approx(sb.objective)
    assert not np.allclose(sa.x, sb.x)
    rng = np.random.default_rng(11)
    for tr in (tr_a, tr_b):
        w0 = rng.uniform(0.2, 1.0, tr.layout.size)
        lf0, lg0 = 0.7, rng.normal(size=tr.nlp["g"].numel())
        cases.assert_structured_derivatives_equal_ad(tr, w0, lf0, lg0)


def test_compiled_and_interpreted_per_point_functions_solve_alike(monkeypatch):
    # The same NLP solved with the compiled per-point derivatives and with CasADi's virtual
    # machine (no compiler): same iterations and optimum.
    problem = _problem()
    mesh = ocp.Mesh.uniform(4, 5)
    monkeypatch.setattr(transcription, "JIT_MIN_WORK", 0)  # compile even this small NLP
    transcription._COMPILED.clear()
    compiled = ocp.solve(problem, mesh, reuse=False, tolerance=1e-10)
    assert transcription._COMPILED and all(
        e["compiled"] for e in transcription._COMPILED.values())
    monkeypatch.setattr(transcription, "COMPILER", None)
    transcription._COMPILED.clear()
    interpreted = ocp.solve(problem, mesh, reuse=False, tolerance=1e-10)
    transcription._COMPILED.clear()
    assert compiled.success and interpreted.success
    assert compiled.iterations == interpreted.iterations
    assert compiled.objective == pytest.approx(interpreted.objective, rel=1e-10)
    assert np.allclose(compiled.x, interpreted.x, atol=1e-9)
