"""Test problems for flexmotion.ocp with references that do not use collocation.

Shared by the tests in this folder and by ``benchmarks/ocp_core.py``. Every callable is a
module-level function, so problems built twice share one structure (Solver reuse).

- double integrator, minimum time, rest to rest over d: t_f = 2·sqrt(d), u = +1 then −1;
- brachistochrone (dymos form, g = 9.80665, (0, 10) → x = 10, y = 5): t_f = 1.8016;
- Bryson–Denham with x ≤ ℓ: J = 4/(9ℓ) for ℓ ≤ 1/6 (Bryson & Ho, *Applied Optimal Control*);
- linear-quadratic with a free end: the Riccati ODE integrated backwards by SciPy gives the
  cost ½·x0ᵀP(0)x0 and the costate λ(t) = P(t)·x(t);
- scalar LQ ẋ = u, J = ½∫(x² + u²): P(t) = tanh(T − t), J = ½·tanh(T)·x0².
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from flexmotion import ocp

G = 9.80665  # standard gravity (m/s²), the brachistochrone's
BRACHISTOCHRONE_TF = 1.8016  # dymos' published optimum for this set-up (4 digits)
SIM_RTOL, SIM_ATOL = 1e-11, 1e-12  # re-simulation tolerances (far below the NLP's)


# -- double integrator ---------------------------------------------------------------------------
def _di_dynamics(x, u, t, p):
    return ca.vertcat(x[1], u[0])


def _di_residual(x, xd, u, t, p):
    return ca.vertcat(xd[0] - x[1], xd[1] - u[0])


def double_integrator(distance: float = 1.0, *, implicit: bool = False) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x"), ocp.Variable("v")],
        controls=[ocp.Variable("u", lower=-1, upper=1)],
        dynamics=ocp.Implicit(_di_residual) if implicit else ocp.Explicit(_di_dynamics),
        final_time=ocp.FreeTime(lower=0.1, upper=10, guess=1.5),
        initial_state={"x": 0.0, "v": 0.0},
        final_state={"x": distance, "v": 0.0},
        objective=ocp.MinimumTime(),
    )


# -- brachistochrone ----------------------------------------------------------------------------
def _brach_dynamics(x, u, t, p):
    v, theta = x[2], u[0]
    return ca.vertcat(v * ca.sin(theta), -v * ca.cos(theta), G * ca.cos(theta))


def _brach_residual(x, xd, u, t, p):
    return xd - _brach_dynamics(x, u, t, p)


def brachistochrone(*, implicit: bool = False) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x", 0, 10), ocp.Variable("y", 0, 10), ocp.Variable("v", 0, 100)],
        controls=[ocp.Variable("theta", 0.01, np.pi, guess=1.0)],
        dynamics=ocp.Implicit(_brach_residual) if implicit else ocp.Explicit(_brach_dynamics),
        final_time=ocp.FreeTime(lower=0.5, upper=10, guess=2.0),
        initial_state={"x": 0.0, "y": 10.0, "v": 0.0},
        final_state={"x": 10.0, "y": 5.0},
    )


# -- Bryson–Denham --------------------------------------------------------------------------------
def _energy(x, u, t, p):
    return 0.5 * u[0] ** 2


def bryson_denham(ell: float = 1.0 / 9.0) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x", upper=ell), ocp.Variable("v")],
        controls=[ocp.Variable("u")],
        dynamics=ocp.Explicit(_di_dynamics),
        final_time=1.0,
        initial_state={"x": 0.0, "v": 1.0},
        final_state={"x": 0.0, "v": -1.0},
        objective=ocp.Objective(lagrange=_energy),
    )


# -- linear-quadratic against Riccati ----------------------------------------------------------
LQ_A = np.array([[0.0, 1.0], [-2.0, -0.3]])
LQ_B = np.array([[0.0], [1.0]])
LQ_Q = np.diag([1.0, 0.5])
LQ_R = np.array([[0.2]])
LQ_S = np.diag([2.0, 1.0])  # terminal weight ½·x(T)ᵀ·S·x(T)
LQ_T = 3.0
LQ_X0 = np.array([1.0, 0.0])
LQ_E = (1.0, 0.5)  # E(x) = diag(1 + a·x0², 2 + b·sin x1) for the E(x)·ẋ = F form


def _lq_dynamics(x, u, t, p):
    return ca.DM(LQ_A) @ x + ca.DM(LQ_B) @ u


def _lq_residual(x, xd, u, t, p):
    e = ca.vertcat(1 + LQ_E[0] * x[0] ** 2, 2 + LQ_E[1] * ca.sin(x[1]))
    return e * xd - e * _lq_dynamics(x, u, t, p)  # E(x)·ẋ = E(x)·(A x + B u)


def _lq_running(x, u, t, p):
    return 0.5 * (x.T @ ca.DM(LQ_Q) @ x + u.T @ ca.DM(LQ_R) @ u)


def _lq_terminal(x0, xf, t0, tf, p):
    return 0.5 * xf.T @ ca.DM(LQ_S) @ xf


def linear_quadratic(*, implicit: bool = False) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x1"), ocp.Variable("x2")],
        controls=[ocp.Variable("u")],
        dynamics=ocp.Implicit(_lq_residual) if implicit else ocp.Explicit(_lq_dynamics),
        final_time=LQ_T,
        initial_state={"x1": LQ_X0[0], "x2": LQ_X0[1]},
        objective=ocp.Objective(mayer=_lq_terminal, lagrange=_lq_running),
    )


@dataclass(frozen=True)
class RiccatiReference:
    cost: float
    P: object  # t -> (2, 2)


def riccati_reference() -> RiccatiReference:
    """−Ṗ = AᵀP + PA − PBR⁻¹BᵀP + Q, P(T) = S, integrated backwards (RK45, tight tolerances)."""
    r_inv = np.linalg.inv(LQ_R)

    def rhs(t, pv):
        P = pv.reshape(2, 2)
        return -(LQ_A.T @ P + P @ LQ_A - P @ LQ_B @ r_inv @ LQ_B.T @ P + LQ_Q).ravel()

    sol = solve_ivp(rhs, (LQ_T, 0.0), LQ_S.ravel(), rtol=1e-12, atol=1e-13, dense_output=True)

    def P(t):
        return sol.sol(t).reshape(2, 2)

    return RiccatiReference(cost=0.5 * LQ_X0 @ P(0.0) @ LQ_X0, P=P)


# -- scalar LQ, closed form -------------------------------------------------------------------
def _scalar_dynamics(x, u, t, p):
    return u[0]


def _scalar_running(x, u, t, p):
    return 0.5 * (x[0] ** 2 + u[0] ** 2)


def scalar_lq(horizon: float) -> ocp.Problem:
    return ocp.Problem(
        states=[ocp.Variable("x")],
        controls=[ocp.Variable("u")],
        dynamics=ocp.Explicit(_scalar_dynamics),
        final_time=horizon,
        initial_state={"x": 1.0},
        objective=ocp.Objective(lagrange=_scalar_running),
    )


def scalar_lq_cost(horizon: float) -> float:
    return 0.5 * np.tanh(horizon)


# -- re-simulation -------------------------------------------------------------------------------
def resimulate(solution: ocp.Solution) -> np.ndarray:
    """Integrate the dynamics with the interpolated control, interval by interval.

    The control is each interval's LGR polynomial, continuous inside an interval but not across
    breakpoints, so each interval is its own initial-value problem. Starts from x(t0) of the
    solution; returns x(tf), shape (n_x,).
    """
    problem, t = solution.problem, solution.t
    x = solution.x[:, 0].copy()
    for k in range(solution.mesh.n_intervals):
        nodes = solution.mesh.interval_nodes(k)
        ta, tb = t[nodes.start], t[nodes.stop - 1]
        inside = (ta + 1e-12 * (tb - ta), tb - 1e-12 * (tb - ta))

        def rhs(tt, xx, inside=inside):
            # Evaluate the control of *this* interval (nudged inside it at the ends).
            tc = np.clip(tt, *inside)
            return problem.state_derivative(xx, solution.control(tc), tt, solution.p)

        x = solve_ivp(rhs, (ta, tb), x, rtol=SIM_RTOL, atol=SIM_ATOL, method="DOP853").y[:, -1]
    return x


def assert_structured_derivatives_equal_ad(tr, w0, lf0, lg0) -> None:
    """The transcription's grad f, jac g and upper Lagrangian Hessian at (w0, lf0, lg0) equal
    CasADi's AD of the whole NLP (the second method)."""
    w, f, g = tr.nlp["x"], tr.nlp["f"], tr.nlp["g"]
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", g.numel())
    ad = ca.Function(
        "ad", [w, lam_f, lam_g],
        [ca.gradient(f, w), ca.jacobian(g, w),
         ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), w)[0])],
    )
    grad_ad, jac_ad, hess_ad = (np.asarray(ca.densify(m)) for m in ad(w0, lf0, lg0))
    opts = tr.options
    grad = np.asarray(opts["grad_f"](w0, [])[1]).ravel()
    jac = np.asarray(ca.densify(opts["jac_g"](w0, [])[1]))
    hess = np.asarray(ca.densify(opts["hess_lag"](w0, [], lf0, lg0)))
    assert np.allclose(grad, grad_ad.ravel(), rtol=1e-12, atol=1e-12)
    assert np.allclose(jac, jac_ad, rtol=1e-12, atol=1e-12)
    assert np.allclose(hess, hess_ad, rtol=1e-12, atol=1e-11)
