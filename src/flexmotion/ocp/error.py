"""Mesh error estimates for LGR collocation, interval by interval (pure NumPy).

The estimate drives :mod:`flexmotion.ocp.refine`. In each mesh interval with N LGR points the
state is a polynomial of degree N and the control one of degree N - 1. Three measures are
computed on a finer point set (the N + 1 LGR points of the same interval plus its end):

- **Collocation error** (Patterson & Rao, ACM TOMS 41, 2014; Patterson, Hager & Rao, OCAM
  36, 2015): integrate the dynamics evaluated on the interpolated state and control with
  the (N+1)-point Radau integration matrix, starting from the interval's first state, and
  compare with the interpolated state. Relative per state to ``1 + max |x|`` over the interval.
- **Path-constraint and state-bound violation** between the nodes, relative to
  ``max(1 + |bound|, scale)`` (the constraint's own ``scale`` when it gives one).
- **Simulation error** (optional, more expensive): integrate the dynamics forward with
  ``scipy.integrate.solve_ivp`` from each interval's start under the interpolated control and
  compare with the interpolated state. It catches a converged NLP whose trajectory does not
  satisfy the dynamics between the nodes.

Optionally (``clip_controls``) both integrations clip the interpolated control to its bounds,
the control that can be applied. A state driven by the control alone (``tau' = u``) has a
collocation error of exactly zero otherwise (its derivative polynomial *is* the control
polynomial), so the overshoot of the control polynomial across a switch is invisible in that
state; states further down an integrator chain do see the switch either way.

The smoothness indicator (the decay rate of the Legendre coefficients of the state
polynomial) is in :mod:`flexmotion.ocp.smoothness`; its names are importable from here too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.polynomial import legendre

from flexmotion.errors import ConfigError
from flexmotion.ocp.collocation import (
    interpolation_matrix,
    lgr_differentiation_matrix,
    lgr_nodes,
    support_points,
)
from flexmotion.ocp.mesh import Mesh
from flexmotion.ocp.problem import Explicit, Problem, _as_list
from flexmotion.ocp.smoothness import (
    DECAY_FLOOR,
    DECAY_MIN_DEGREE,
    RESOLVED_DECAY,
    decay_rate,
    legendre_coefficients,
)

__all__ = [
    "DECAY_FLOOR",
    "DECAY_MIN_DEGREE",
    "RESOLVED_DECAY",
    "MeshErrors",
    "collocation_error",
    "costate_error",
    "estimate_errors",
    "decay_rate",
    "fine_points",
    "legendre_coefficients",
    "radau_integration_matrix",
    "relative_scale",
    "simulation_error",
]

BRACKET_FRACTION = 0.1  # width of a jump's bracket, as a fraction of its point spacing
BRACKET_QUADRATURE = 16  # Gauss points that integrate the control across a jump
JUMP_FRACTION = 0.25  # a control change this large (of its range) between two points is a jump
ACTIVE_BOUND_TOL = 1e-7  # a state this close (relative) to a bound has the bound active
SIMULATION_ATOL_RATIO = 1e-3  # simulation atol = this * rtol (states are O(1) after scaling)
_GAUSS = legendre.leggauss(BRACKET_QUADRATURE)


def relative_scale(values: np.ndarray) -> np.ndarray:
    """GPOPS-II error scale ``1 + max |x|`` per row.

    Parameters
    ----------
    values : ndarray, shape (n_rows, n_points)

    Returns
    -------
    ndarray, shape (n_rows,)
    """
    return 1.0 + np.max(np.abs(values), axis=1)


@lru_cache(maxsize=128)
def _integration_cached(n: int) -> np.ndarray:
    # D @ X = (h/2) F with D = [d0 | D1] and rows of D summing to zero gives
    # X[1:] - X[0] = (h/2) D1^{-1} F: the integral form of the Radau collocation equations
    # (Garg et al., Comput. Optim. Appl. 49, 2011).
    matrix = np.linalg.inv(lgr_differentiation_matrix(n)[:, 1:])
    matrix.setflags(write=False)
    return matrix


def radau_integration_matrix(n: int) -> np.ndarray:
    """The N × N Radau integration matrix.

    Parameters
    ----------
    n : int
        Number of LGR points N ≥ 1.

    Returns
    -------
    ndarray, shape (n, n)
        ``A @ f(lgr_nodes(n))`` is the integral from -1 of the degree N - 1 interpolant of
        ``f`` to each of ``support_points(n)[1:]`` (the LGR points after -1, then +1); exact
        when ``f`` is a polynomial of degree ≤ N - 1.
    """
    return _integration_cached(int(n)).copy()


@lru_cache(maxsize=128)
def _fine_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Interpolation from support points / LGR nodes of degree n to the fine points."""
    tau_fine = fine_points(n)
    states = interpolation_matrix(support_points(n), tau_fine).T  # (n + 1, n + 2)
    controls = interpolation_matrix(lgr_nodes(n), tau_fine[:-1]).T  # (n, n + 1)
    states.setflags(write=False)
    controls.setflags(write=False)
    return states, controls


def fine_points(degree: int) -> np.ndarray:
    """Where an interval of ``degree`` LGR points is checked: the N + 1 LGR points and +1.

    Returns
    -------
    ndarray, shape (degree + 2,)
    """
    return support_points(degree + 1)


def collocation_error(
    interval: tuple[float, float],
    state: np.ndarray,
    control: np.ndarray,
    derivative: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    *,
    control_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """GPOPS-II relative error of one interval on its finer point set.

    With ``control_bounds`` the interpolated control is clipped to them before the dynamics
    are evaluated (the control that can be applied; see the module docstring).

    Parameters
    ----------
    interval : (float, float)
        Start and end time of the interval.
    state : ndarray, shape (n_x, n + 1)
        State at ``support_points(n)`` of the interval.
    control : ndarray, shape (n_u, n)
        Control at ``lgr_nodes(n)``.
    derivative : callable
        ``derivative(x, u, t) -> xdot`` on arrays ``(n_x, m)``, ``(n_u, m)``, ``(m,)``,
        returning ``(n_x, m)``.
    control_bounds : (ndarray, ndarray), shapes (n_u,), optional
        Lower and upper control bounds (``±inf`` where unbounded).

    Returns
    -------
    error : ndarray, shape (n_x,)
        ``max_l |X_int(s_l) - X(s_l)| / (1 + max |X|)`` per state over the fine points.
    t_fine : ndarray, shape (n + 2,)
        The fine points in time (N + 1 LGR points and the interval end).
    x_fine : ndarray, shape (n_x, n + 2)
        Interpolated state there.
    u_fine : ndarray, shape (n_u, n + 1)
        Interpolated control at the N + 1 fine LGR points (not at the end), clipped if asked.
    """
    start, end = interval
    n = state.shape[1] - 1
    tau_fine = fine_points(n)
    to_fine, controls_to_fine = _fine_matrices(n)
    x_fine = state @ to_fine
    u_fine = control @ controls_to_fine
    if control_bounds is not None:
        u_fine = np.clip(u_fine, control_bounds[0][:, None], control_bounds[1][:, None])
    t_fine = start + (end - start) * (tau_fine + 1.0) / 2.0
    xdot = derivative(x_fine[:, :-1], u_fine, t_fine[:-1])
    integrated = x_fine[:, :1] + (end - start) / 2.0 * xdot @ radau_integration_matrix(n + 1).T
    scale = relative_scale(np.hstack([state, x_fine]))
    error = np.max(np.abs(integrated - x_fine[:, 1:]), axis=1) / scale
    return error, t_fine, x_fine, u_fine


def simulation_error(
    t_fine: np.ndarray,
    x_fine: np.ndarray,
    control: Callable[[float], np.ndarray],
    derivative: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    *,
    rtol: float,
    atol: float,
) -> np.ndarray:
    """Relative error of the interpolated state against a forward simulation.

    Parameters
    ----------
    t_fine : ndarray, shape (m,)
        Increasing check times; the simulation starts at ``t_fine[0]`` from ``x_fine[:, 0]``.
    x_fine : ndarray, shape (n_x, m)
        Interpolated state at ``t_fine``.
    control : callable
        ``control(t) -> (n_u,)``, the interpolated control.
    derivative : callable
        As in :func:`collocation_error`.
    rtol, atol : float
        Integrator tolerances (keep them well below the refinement tolerance).

    Returns
    -------
    ndarray, shape (n_x,)
        ``max |x_sim - x| / (1 + max |x|)`` per state; ``inf`` if the integration fails.
    """
    from scipy.integrate import solve_ivp

    def rhs(t: float, x: np.ndarray) -> np.ndarray:
        return derivative(x[:, None], control(t)[:, None], np.array([t]))[:, 0]

    result = solve_ivp(
        rhs,
        (t_fine[0], t_fine[-1]),
        x_fine[:, 0],
        method="LSODA",
        t_eval=t_fine,
        rtol=rtol,
        atol=atol,
    )
    if not result.success or result.y.shape[1] != t_fine.size:
        return np.full(x_fine.shape[0], np.inf)
    return np.max(np.abs(result.y - x_fine), axis=1) / relative_scale(x_fine)


@dataclass(frozen=True)
class MeshErrors:
    """Error estimates of one solution, per mesh interval.

    Attributes
    ----------
    collocation : ndarray, shape (n_intervals, n_x)
        GPOPS-II relative collocation error per interval and state.
    path : ndarray, shape (n_intervals,)
        Largest relative path-constraint violation on the fine points (0 without constraints).
    simulation : ndarray, shape (n_intervals, n_x) or None
        Forward-simulation relative error, when computed.
    decay : ndarray, shape (n_intervals,)
        Smallest Legendre decay rate over the states (``inf`` where resolved or where the
        interval has too few points to judge, i.e. fewer than ``DECAY_MIN_DEGREE``).
    jump : ndarray, shape (n_intervals,)
        Largest change of a control between neighbouring collocation points of the interval,
        as a fraction of that control's range over the whole solution (0 without controls).
    bracket : ndarray, shape (n_intervals, 2)
        Normalised mesh positions ``s`` of a narrow bracket around that largest change, where
        a switch or a steep front most likely lies (see ``_switch_bracket``).
    costate : ndarray, shape (n_intervals, n_x) or None
        Relative collocation error of the costate equation ``lambda' = -H_x`` (see
        :func:`costate_error`); None when not computed (no costates given, or path
        constraints, whose multipliers would enter ``H``). 0 in intervals where a state
        bound is active (the costate may jump there).
    """

    collocation: np.ndarray
    path: np.ndarray
    simulation: np.ndarray | None
    decay: np.ndarray
    jump: np.ndarray
    bracket: np.ndarray
    costate: np.ndarray | None = None

    def driving(self, estimate: str, *, costate: bool = True) -> np.ndarray:
        """The error per interval that drives refinement, shape (n_intervals,).

        ``estimate`` is "collocation", "simulation" or "both" (the larger); the path
        violation always counts, and the costate error too when ``costate`` and computed.
        """
        parts = [self.path]
        if costate and self.costate is not None:
            parts.append(np.max(self.costate, axis=1))
        if estimate in ("collocation", "both"):
            parts.append(np.max(self.collocation, axis=1))
        if estimate in ("simulation", "both"):
            if self.simulation is None:
                raise ConfigError(f"estimate {estimate!r} needs the simulation error, not computed")
            parts.append(np.max(self.simulation, axis=1))
        return np.max(np.vstack(parts), axis=0)


def _path_function(problem: Problem) -> tuple | None:
    """Numeric ``g(x, u, t, p)`` of all path constraints, their bounds and row scales.

    Returns None without path constraints, else ``(function, lower, upper, scale)`` with
    arrays of shape (n_g,); ``scale`` is ``nan`` on rows whose constraint gives none.
    """
    if not problem.path_constraints:
        return None
    x = ca.SX.sym("x", problem.n_x)
    u = ca.SX.sym("u", problem.n_u)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", problem.n_p)
    rows, lower, upper, scale = [], [], [], []
    for constraint in problem.path_constraints:
        g = ca.vertcat(*_as_list(constraint.function(x, u, t, p)))
        n_g = g.numel()
        rows.append(g)
        lower.append(np.broadcast_to(np.asarray(constraint.lower, dtype=float), (n_g,)))
        upper.append(np.broadcast_to(np.asarray(constraint.upper, dtype=float), (n_g,)))
        given = np.nan if constraint.scale is None else constraint.scale
        scale.append(np.broadcast_to(np.asarray(given, dtype=float), (n_g,)))
    function = ca.Function("g", [x, u, t, p], [ca.vertcat(*rows)])
    return function, np.concatenate(lower), np.concatenate(upper), np.concatenate(scale)


def _bound_violation(
    g: np.ndarray, lower: np.ndarray, upper: np.ndarray, scale: np.ndarray | None = None
) -> float:
    """Largest ``max(lower - g, g - upper, 0) / max(1 + |bound|, scale)``.

    ``g`` is (n_rows, n_points); ``scale`` (n_rows,) may hold ``nan`` for "none given".
    """
    with np.errstate(invalid="ignore"):
        below = np.where(np.isfinite(lower)[:, None], (lower[:, None] - g), 0.0)
        above = np.where(np.isfinite(upper)[:, None], (g - upper[:, None]), 0.0)
    given = np.zeros(lower.shape) if scale is None else np.nan_to_num(scale, nan=0.0)
    low_scale = np.maximum(1 + np.abs(np.where(np.isfinite(lower), lower, 0.0)), given)[:, None]
    high_scale = np.maximum(1 + np.abs(np.where(np.isfinite(upper), upper, 0.0)), given)[:, None]
    violation = np.maximum(np.maximum(below / low_scale, above / high_scale), 0.0)
    return float(np.max(violation)) if violation.size else 0.0


def _derivative_function(problem: Problem, p: np.ndarray) -> Callable:
    """``xdot(x, u, t)`` on arrays of points: one SX Function (explicit dynamics) or the
    core's ``problem.state_derivative`` (implicit)."""
    if not isinstance(problem.dynamics, Explicit):
        return lambda xs, us, ts: problem.state_derivative(xs, us, ts, p).reshape(problem.n_x, -1)
    x = ca.SX.sym("x", problem.n_x)
    u = ca.SX.sym("u", problem.n_u)
    t = ca.SX.sym("t")
    ps = ca.SX.sym("p", problem.n_p)
    f = ca.vertcat(*_as_list(problem.dynamics.function(x, u, t, ps)))
    function = ca.Function("f", [x, u, t, ps], [f])

    def explicit(xs, us, ts):
        n = np.size(ts)
        columns = np.tile(p[:, None], n)
        return np.asarray(function(xs, us, np.reshape(ts, (1, n)), columns)).reshape(-1, n)

    return explicit


def _costate_rhs(problem: Problem) -> Callable | None:
    """``-H_x(x, u, t, p, lambda)`` on arrays of points, or None with path constraints.

    ``H = L + lambda . f``; for implicit dynamics ``r(x, xdot, u, t, p) = 0`` the sensitivity
    is ``f_x = -r_xdot^-1 r_x`` (the core's costates are those of that explicit equivalent).
    """
    if problem.path_constraints:
        return None
    x = ca.SX.sym("x", problem.n_x)
    u = ca.SX.sym("u", problem.n_u)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", problem.n_p)
    lam = ca.SX.sym("lam", problem.n_x)
    lagrange = problem.objective.lagrange
    cost = ca.SX(0) if lagrange is None else ca.vertcat(*_as_list(lagrange(x, u, t, p)))[0]
    if isinstance(problem.dynamics, Explicit):
        f = ca.vertcat(*_as_list(problem.dynamics.function(x, u, t, p)))
        rhs = ca.Function("rhs", [x, u, t, p, lam], [-ca.gradient(cost + ca.dot(lam, f), x)])

        def explicit(xs, us, ts, ps, lams):
            n = ts.size
            # A Function called on (rows, n) inputs evaluates column by column.
            return np.asarray(rhs(xs, us, ts[None, :], np.tile(ps[:, None], n), lams))

        return explicit
    xd = ca.SX.sym("xd", problem.n_x)
    r = ca.vertcat(*_as_list(problem.dynamics.residual(x, xd, u, t, p)))
    parts = ca.Function(
        "parts", [x, xd, u, t, p], [ca.gradient(cost, x), ca.jacobian(r, x), ca.jacobian(r, xd)]
    )

    def implicit(xs, us, ts, ps, lams):
        xds = problem.state_derivative(xs, us, ts, ps).reshape(problem.n_x, -1)
        out = np.empty_like(xs)
        for j in range(ts.size):
            cost_x, r_x, r_xd = (
                np.asarray(m) for m in parts(xs[:, j], xds[:, j], us[:, j], ts[j], ps)
            )
            out[:, j] = -cost_x.ravel() + r_x.T @ np.linalg.solve(r_xd.T, lams[:, j])
        return out

    return implicit


def costate_error(
    interval: tuple[float, float],
    state: np.ndarray,
    control: np.ndarray,
    costate: np.ndarray,
    rhs: Callable,
    p: np.ndarray,
    *,
    control_bounds: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """The GPOPS-II estimate applied to the costate equation ``lambda' = -H_x``.

    The state estimate measures whether the interpolants satisfy the dynamics, not whether
    they are optimal: where the dynamics are nearly linear almost any state/control pair is
    consistent (the hypersensitive problem's final layer). The LGR costates (Garg et al.,
    Comput. Optim. Appl. 49, 2011) satisfy the collocated adjoint equation at the nodes;
    integrating ``-H_x`` of the interpolants on the N + 1 fine points and comparing with the
    interpolated costate shows how well optimality holds between the nodes.

    Parameters
    ----------
    interval : (float, float)
    state : ndarray, shape (n_x, n + 1)
    control : ndarray, shape (n_u, n)
    costate : ndarray, shape (n_x, n + 1)
        Costates at the support points.
    rhs : callable
        ``rhs(x, u, t, p, lambda) -> -H_x`` on arrays of points (``_costate_rhs``).
    p : ndarray, shape (n_p,)
    control_bounds : (ndarray, ndarray), optional

    Returns
    -------
    ndarray, shape (n_x,)
        ``max |Lambda_int - Lambda| / (1 + max |lambda|)`` per costate over the fine points.
    """
    start, end = interval
    n = state.shape[1] - 1
    tau_fine = fine_points(n)
    to_fine, controls_to_fine = _fine_matrices(n)
    x_fine, lam_fine = state @ to_fine, costate @ to_fine
    u_fine = control @ controls_to_fine
    if control_bounds is not None:
        u_fine = np.clip(u_fine, control_bounds[0][:, None], control_bounds[1][:, None])
    t_fine = start + (end - start) * (tau_fine + 1.0) / 2.0
    slope = rhs(x_fine[:, :-1], u_fine, t_fine[:-1], p, lam_fine[:, :-1])
    integrated = lam_fine[:, :1] + (end - start) / 2.0 * slope @ radau_integration_matrix(n + 1).T
    scale = relative_scale(np.hstack([costate, lam_fine]))
    return np.max(np.abs(integrated - lam_fine[:, 1:]), axis=1) / scale


def _switch_bracket(
    control: np.ndarray,
    tau_nodes: np.ndarray,
    j: int,
    s_nodes: np.ndarray,
    bounds: tuple[float, float],
) -> tuple[float, float]:
    """A narrow bracket of a jump between collocation points ``j`` and ``j + 1``.

    The jump is located as the impulse-equivalent switch of the (clipped) control polynomial
    between the two points: the fraction ``f = int (u - u_{j+1}) / (u_j - u_{j+1})`` of the
    gap at which a clean step from ``u_j`` to ``u_{j+1}`` has the same integral. The bracket is
    ``BRACKET_FRACTION`` of the gap around it (inside the gap), so a well-located switch lands
    in a subinterval many times narrower than the point spacing.

    Returns
    -------
    (float, float)
        Normalised mesh positions ``s`` of the bracket.
    """
    before, after = control[j], control[j + 1]
    gauss, weights = _GAUSS
    tau = tau_nodes[j] + (tau_nodes[j + 1] - tau_nodes[j]) * (gauss + 1) / 2
    values = np.clip(control @ interpolation_matrix(tau_nodes, tau).T, *bounds)
    fraction = 0.5  # no change at all between the points: the middle of the gap
    if before != after:
        fraction = float(np.clip(weights @ ((values - after) / (before - after)) / 2, 0, 1))
    gap = s_nodes[j + 1] - s_nodes[j]
    half = BRACKET_FRACTION * gap / 2
    centre = np.clip(s_nodes[j] + fraction * gap, s_nodes[j] + half, s_nodes[j + 1] - half)
    return float(centre - half), float(centre + half)


def estimate_errors(
    problem: Problem,
    mesh: Mesh,
    t: np.ndarray,
    x: np.ndarray,
    u: np.ndarray,
    p: np.ndarray,
    *,
    tolerance: float,
    simulate: bool = False,
    simulation_rtol: float = 1e-10,
    costates: np.ndarray | None = None,
    clip_controls: bool = False,
) -> MeshErrors:
    """Error estimates of a collocation solution on every interval of its mesh.

    Parameters
    ----------
    problem : Problem
        Supplies the dynamics (``problem.state_derivative``, explicit or implicit) and path
        constraints.
    mesh : Mesh
        The mesh the solution was computed on.
    t : ndarray, shape (n_nodes,)
        Node times.
    x : ndarray, shape (n_x, n_nodes)
        States at the nodes.
    u : ndarray, shape (n_u, n_points)
        Controls at the collocation points.
    p : ndarray, shape (n_p,)
        Static parameters.
    tolerance : float
        Refinement tolerance; sets the noise floor of the Legendre decay fit.
    simulate : bool
        Also compute the forward-simulation error.
    simulation_rtol : float
        Its relative tolerance.
    costates : ndarray, shape (n_x, n_nodes), optional
        Costate estimates at the nodes; with them (and no path constraints) the costate
        error is computed too.
    clip_controls : bool
        Clip the interpolated controls to their bounds before the dynamics see them (see the
        module docstring). False (default) is the published GPOPS-II estimate.

    Returns
    -------
    MeshErrors
    """
    t = np.asarray(t, dtype=float)
    x = np.atleast_2d(np.asarray(x, dtype=float))
    u = np.asarray(u, dtype=float)
    u = u.reshape(problem.n_u, -1) if u.size else np.zeros((problem.n_u, mesh.n_points))
    p = np.asarray(p, dtype=float).ravel()
    if t.shape != (mesh.n_nodes,) or x.shape != (problem.n_x, mesh.n_nodes):
        raise ConfigError(
            f"`t` and `x` must have shapes ({mesh.n_nodes},) and ({problem.n_x}, "
            f"{mesh.n_nodes}) for this mesh, got {t.shape} and {x.shape}"
        )

    derivative = _derivative_function(problem, p)

    path = _path_function(problem)
    u_bounds = (
        np.array([v.lower for v in problem.controls]),
        np.array([v.upper for v in problem.controls]),
    )
    u_limits = u_bounds  # the real bounds, for locating jumps
    if not clip_controls:  # GPOPS-II as published: the control polynomial as it is
        u_bounds = (np.full(problem.n_u, -np.inf), np.full(problem.n_u, np.inf))
    x_bounds = (
        np.array([v.lower for v in problem.states]),
        np.array([v.upper for v in problem.states]),
    )
    n_k = mesh.n_intervals
    adjoint = None if costates is None else _costate_rhs(problem)
    costate = None if adjoint is None else np.zeros((n_k, problem.n_x))
    collocation = np.zeros((n_k, problem.n_x))
    violation = np.zeros(n_k)
    simulation = np.zeros((n_k, problem.n_x)) if simulate else None
    decay = np.full(n_k, RESOLVED_DECAY)
    jump = np.zeros(n_k)
    bracket = np.repeat(mesh.breakpoints[:-1, None], 2, axis=1)
    u_range = np.ptp(u[:, : mesh.n_points], axis=1) if problem.n_u else np.zeros(0)
    u_range = np.maximum(u_range, np.finfo(float).tiny)
    # the dynamics and path rows at every interval's fine points in one call each (one call
    # per interval cost 190 of the 470 ms of an estimate on the 467-point robot mesh)
    xdots, path_rows = _at_fine_points(mesh, t, x, u, p, derivative, path, u_bounds)
    for k, degree in enumerate(mesh.degrees):
        nodes = mesh.interval_nodes(k)
        state = x[:, nodes]
        control = u[:, mesh.offsets[k] : mesh.offsets[k + 1]]
        start, end = float(t[nodes.start]), float(t[nodes.stop - 1])
        collocation[k], t_fine, x_fine, u_fine = collocation_error(
            (start, end), state, control, lambda xs, us, ts, k=k: xdots[k],
            control_bounds=u_bounds
        )
        violation[k] = _bound_violation(x_fine, *x_bounds)
        if costate is not None and not _bound_active(state, *x_bounds):
            costate[k] = costate_error(
                (start, end),
                state,
                control,
                np.asarray(costates)[:, nodes],
                adjoint,
                p,
                control_bounds=u_bounds,
            )
        if path is not None:
            violation[k] = max(violation[k], _bound_violation(path_rows[k], *path[1:]))
        if problem.n_u and degree > 1:
            relative = np.abs(np.diff(control, axis=1)) / u_range[:, None]
            row, j = np.unravel_index(int(np.argmax(relative)), relative.shape)
            jump[k] = relative[row, j]
            s_nodes = mesh.nodes[mesh.offsets[k] : mesh.offsets[k + 1]]
            bracket[k] = s_nodes[j], s_nodes[j + 1]
            if jump[k] >= JUMP_FRACTION:  # only a jump is worth locating
                bounds = (u_limits[0][row], u_limits[1][row])
                bracket[k] = _switch_bracket(control[row], lgr_nodes(degree), j, s_nodes, bounds)
        if degree >= DECAY_MIN_DEGREE:
            floor = DECAY_FLOOR * tolerance * relative_scale(state)
            decay[k] = np.min(decay_rate(legendre_coefficients(state), floor=floor))
        if simulation is not None:
            tau_nodes = lgr_nodes(degree)

            def control_at(time, control=control, start=start, end=end, tau_nodes=tau_nodes):
                tau = 2 * (time - start) / (end - start) - 1
                value = control @ interpolation_matrix(tau_nodes, [tau])[0]
                return np.clip(value, *u_bounds)

            simulation[k] = simulation_error(
                t_fine,
                x_fine,
                control_at,
                derivative,
                rtol=simulation_rtol,
                atol=SIMULATION_ATOL_RATIO * simulation_rtol,
            )
    return MeshErrors(
        collocation=collocation,
        path=violation,
        simulation=simulation,
        decay=decay,
        jump=jump,
        bracket=bracket,
        costate=costate,
    )


def _at_fine_points(mesh, t, x, u, p, derivative, path, u_bounds) -> tuple[list, list]:
    """Per interval, ẋ and the path rows at the fine points :func:`collocation_error` uses."""
    inputs = []
    for k, degree in enumerate(mesh.degrees):
        nodes = mesh.interval_nodes(k)
        to_fine, controls_to_fine = _fine_matrices(degree)
        u_fine = u[:, mesh.offsets[k] : mesh.offsets[k + 1]] @ controls_to_fine
        u_fine = np.clip(u_fine, u_bounds[0][:, None], u_bounds[1][:, None])
        start, end = float(t[nodes.start]), float(t[nodes.stop - 1])
        t_fine = start + (end - start) * (fine_points(degree)[:-1] + 1.0) / 2.0
        inputs.append(((x[:, nodes] @ to_fine)[:, :-1], u_fine, t_fine))
    xs, us, ts = (np.hstack([a[i] for a in inputs]) for i in range(3))
    ends = np.cumsum([a[2].size for a in inputs])[:-1]
    xdots = np.split(derivative(xs, us, ts), ends, axis=1)
    if path is None:
        return xdots, [None] * len(inputs)
    rows = np.asarray(path[0].map(ts.size)(xs, us, ts[None, :], np.tile(p[:, None], ts.size)))
    return xdots, np.split(rows, ends, axis=1)


def _bound_active(state: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> bool:
    """Whether any node of the interval has a state on one of its finite bounds."""
    margin = ACTIVE_BOUND_TOL * (1 + np.abs(np.where(np.isfinite(lower), lower, 0.0)))
    low = np.isfinite(lower)[:, None] & (state <= (lower + margin)[:, None])
    margin = ACTIVE_BOUND_TOL * (1 + np.abs(np.where(np.isfinite(upper), upper, 0.0)))
    high = np.isfinite(upper)[:, None] & (state >= (upper - margin)[:, None])
    return bool(np.any(low | high))
