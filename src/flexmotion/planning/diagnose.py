"""Why a plan failed, and how much the limits must give for it to succeed.

Two tools for a move that IPOPT reports infeasible (or cannot solve):

- :func:`constraint_violations` evaluates every constraint of the point-to-point problem
  (MODEL.md §5, :mod:`flexmotion.planning.problem`) at the solver's last iterate and names the
  worst ones with the node time ("elastic displacement Δy at t = 0.021 s: 0.31 mm, bound
  0.2 mm"); :func:`explain_failure` turns them into one line with a hint.
- :func:`elastic_limits` is the *elastic mode*: it solves the same move with a slack ratio
  s_k ≥ 1 on each chosen limit (|g| ≤ s_k·bound_k), minimising the weighted sum
  Σ w_k (s_k − 1) at fixed or free final time, and reports the factor per limit — how much
  each limit must be relaxed for the move to become feasible. This is the elastic
  programming idea of Brown & Graves (1975) and Chinneck's infeasibility analysis
  (*Feasibility and Infeasibility in Optimization*, 2008, ch. 6–7), applied to the limits of
  an optimal control problem; the slacks are static parameters of the OCP, so the
  transcription (Kong, Chen & Ji's multi-interval LGR) is unchanged.

>>> from flexmotion.planning.diagnose import elastic_limits   # doctest: +SKIP
>>> relaxed = elastic_limits(planner, move, relax=("dx", "dy"), duration=0.04)  # doctest: +SKIP
>>> relaxed.factors, relaxed.relaxed_limits()                               # doctest: +SKIP

See ``docs/hardening.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from flexmotion import ocp
from flexmotion.errors import ConfigError, SingularityError
from flexmotion.ocp.solution import node_derivatives
from flexmotion.planning.guess import quintic_guess
from flexmotion.planning.problem import (
    ENVELOPE_SIGNS,
    ROW_UNITS,
    SCALE_TAU,
    SCALE_TORQUE_RATE,
)

__all__ = [
    "RELAXABLE",
    "ElasticResult",
    "Violation",
    "check_line_crossings",
    "constraint_violations",
    "cross_check_minimum",
    "elastic_limits",
    "explain_failure",
    "plan_with_retries",
]

#: Limits the elastic mode can relax, with the Limits field each scales.
RELAXABLE = {"torque": "torque_max", "torque_rate": "torque_rate_max",
             "speed": "speed_max_rpm", "stress": "stress_max",
             "dx": "dx_max", "dy": "dy_max"}
#: Relative violations below this are reported as satisfied (IPOPT's tolerance is 1e-8
#: on scaled rows; 1e-6 leaves room for the unscaling).
VIOLATION_TOL = 1e-6
#: A limit within this relative distance of its bound at the last iterate is active: with
#: the violated equations it forms the conflict that the hint names.
ACTIVE_TOL = 1e-3
#: Violations listed by :func:`explain_failure`.
EXPLAIN_TOP = 3
#: Upper bound of a slack ratio (a limit 1000× too tight is reported as such).
RELAX_MAX = 1.0e3
#: Weight of t_f / (quintic duration) in the free-time elastic objective: small, so the
#: slacks decide, but it makes the optimum unique in t_f.
TIME_WEIGHT = 1.0e-3
#: Margin that :meth:`ElasticResult.relaxed_limits` adds above the needed factor by default
#: (the factor is met with equality at the slack optimum).
RELAX_MARGIN = 0.01

#: IPOPT outcomes that another starting point often cures (not Infeasible_Problem_Detected:
#: a truly infeasible move would pay every retry; not the wall-time limit: the user's budget).
RETRY_STATUSES = ("Restoration_Failed", "Maximum_Iterations_Exceeded",
                  "Search_Direction_Becomes_Too_Small", "Invalid_Number_Detected",
                  "Error_In_Step_Computation")
#: Durations of the retry guesses, relative to the quintic estimate (longer first: a slower
#: quintic is further inside the limits).
RETRY_FACTORS = (1.4, 0.7, 2.0)
#: Duration factor of the second guess that cross-checks a converged minimum-time plan
#: (shorter: the quasi-static estimate is 1.3–2.6 × the optimum of every move longer than
#: ~60 ms; on benchmarks/cold_start.py 0.7 × found every lower minimum that 1.4 × found and
#: more), and how much lower (relative) its t_f must be for the plan to be re-solved from it:
#: the same minimum from two guesses agrees to ~1e-7, another local minimum differs by 0.1 %
#: or more.
CROSS_CHECK_FACTOR = 0.7
CROSS_CHECK_RTOL = 1e-5

_SYMBOL = {"dx": "Δx", "dy": "Δy"}
#: Poses on the straight line of a move at which the sign of det ∂g/∂η is compared.
CROSSING_SAMPLES = 201
#: Bisection steps that locate a crossing between two samples.
CROSSING_BISECTIONS = 30


def _closure_determinants(robot, poses: np.ndarray) -> np.ndarray:
    """det ∂g/∂η at poses (3, n) with straight links, (n,)."""
    q = np.vstack([poses, np.zeros((robot.nq - 3, poses.shape[1]))])
    theta = np.asarray(robot.theta.map(q.shape[1])(q))
    _, dg_deta, _ = robot.closure.map(q.shape[1])(q, theta)
    blocks = np.asarray(dg_deta).reshape(3, q.shape[1], 3).transpose(1, 0, 2)
    return np.linalg.det(blocks)


def check_line_crossings(robot, move, *, samples: int = CROSSING_SAMPLES) -> None:
    """Raise SingularityError if the straight line of ``move`` crosses a parallel singularity.

    A pointwise check (the singularity measure above its tolerance at sampled poses) misses
    a crossing that falls between two samples: a turn of the platform at the base centroid
    from 0 to −1.15 rad passes through the pose where the three passive rods meet in one
    point (at −0.85 rad) while the singularity measure at each of 21 samples is at least
    0.015, fifteen times its tolerance. There
    det ∂g/∂η, the closure Jacobian in the platform pose, changes sign (a type II
    singularity, Gosselin & Angeles 1990), so a sign change between neighbouring samples is
    a crossing wherever it falls; bisection locates it for the message.

    Parameters
    ----------
    robot : Robot3RRR
        Its ``theta`` and ``closure`` functions; the poses must be reachable (checked before).
    move : Move
    samples : int
        Poses compared along the line.

    Raises
    ------
    SingularityError
        Naming the pose (mm, deg) where the line crosses and its fraction of the way.
    """
    start, goal = np.asarray(move.start, float), np.asarray(move.goal, float)

    def poses(s):
        return start[:, None] + (goal - start)[:, None] * np.atleast_1d(s)

    fractions = np.linspace(0.0, 1.0, samples)
    signs = np.sign(_closure_determinants(robot, poses(fractions)))
    changes = np.nonzero(signs[1:] * signs[:-1] <= 0)[0]
    if changes.size == 0:
        return
    j = int(changes[0])
    low, high = fractions[j], fractions[j + 1]
    for _ in range(CROSSING_BISECTIONS):
        mid = 0.5 * (low + high)
        if np.sign(_closure_determinants(robot, poses(mid))[0]) == signs[j]:
            low = mid
        else:
            high = mid
    eta = poses(0.5 * (low + high))[:, 0]
    raise SingularityError(
        f"the straight line from start to goal (the initial guess) crosses a parallel "
        f"singularity at ({1e3 * eta[0]:.3f} mm, {1e3 * eta[1]:.3f} mm, "
        f"{math.degrees(eta[2]):.3f}°), {100 * low:.1f} % of the way: the passive rods meet "
        "in one point there (det ∂g/∂η changes sign); split the move at a pose on one side "
        "or choose another goal orientation"
    )


@dataclass(frozen=True)
class Violation:
    """The worst violation of one named constraint at the last iterate.

    Attributes
    ----------
    constraint : str
        Human-readable name, e.g. ``"elastic displacement Δy"``, ``"torque τ2"``.
    limit : str or None
        Key in :data:`RELAXABLE` (``"dy"``) for a limit, None for an equation.
    time : float
        Node time of the worst violation (s).
    value : float
        The constraint's value there (SI; for equations the residual relative to its scale).
    bound : float
        The bound it exceeds (SI; 0 for equations).
    relative : float
        Excess relative to the bound (equations: the scaled residual).
    """

    constraint: str
    limit: str | None
    time: float
    value: float
    bound: float
    relative: float

    def __str__(self) -> str:
        if self.limit is None:
            return (f"{self.constraint} at t = {self.time:.4g} s: residual "
                    f"{self.relative:.2e} (scaled)")
        return (f"{self.constraint} at t = {self.time:.4g} s: {self.value:.4g}, bound "
                f"{self.bound:.4g} ({100 * self.relative:+.1f} %)")


def _row_offsets(builder) -> dict[str, slice]:
    offsets, start = {}, 0
    for name, rows in builder.row_groups:
        offsets[name] = slice(start, start + rows)
        start += rows
    return offsets


def _worst(constraint, limit, t, values, bound, threshold) -> Violation | None:
    """The worst node of |values| > bound·(1 + threshold) (values (n_nodes,), SI)."""
    if limit is None:
        relative = np.abs(values)
    else:
        relative = (np.abs(values) - bound) / bound
    j = int(np.argmax(relative))
    if not relative[j] > threshold:
        return None
    return Violation(constraint, limit, float(t[j]), float(values[j]),
                     float(bound), float(relative[j]))


def constraint_violations(planner, solution, *, limits=None,
                          threshold: float = VIOLATION_TOL) -> list[Violation]:
    """Every constraint violated at ``solution``'s iterate, worst first.

    Parameters
    ----------
    planner : Planner
        The planner that produced ``solution`` (its robot and problem rows).
    solution : flexmotion.ocp.Solution
        Typically a failed solve's last iterate (IPOPT keeps it; ``solution.success`` False).
    limits : Limits, optional
        Limits to judge against (default: the planner's).
    threshold : float
        Report relative excesses above this (a negative value, e.g. −1e-3, also lists the
        limits within 0.1 % of their bound: the active ones).

    Returns
    -------
    list of Violation
        One entry per violated constraint and motor/link (its worst node), sorted by
        relative excess; empty when the iterate is feasible to ``VIOLATION_TOL``.
    """
    limits = planner.limits if limits is None else limits
    builder = planner.problem_builder
    robot = builder.robot
    x, u, t = np.asarray(solution.x), np.asarray(solution.u), np.asarray(solution.t)
    # Path rows and controls live on the collocation points (all nodes but the last, where
    # the controls are only extrapolated); states on all nodes.
    xc, uc, tc = x[:, :-1], u[:, :-1], t[:-1]
    rows = np.asarray(builder._constraint_functions.map(xc.shape[1])(xc, uc))
    offsets = _row_offsets(builder)
    tau_names, q_names, qd_names = builder.names
    found: list[Violation | None] = []
    # Variable bounds (IPOPT keeps them at its iterates; a user's iterate may not).
    for i in range(3):
        found.append(_worst(f"torque τ{i + 1}", "torque", t, x[i], limits.torque_max, threshold))
        found.append(_worst(f"torque rate τ̇{i + 1}", "torque_rate", tc, uc[i],
                            limits.torque_rate_max, threshold))
    if robot.modes == 1 and not robot.rigid:
        m_max = builder.curvature_max(limits)
        for i in range(3):
            found.append(_worst(f"root curvature m{i + 1} (stress)", "stress", t,
                                x[3 + 3 + i], m_max, threshold))
    for name, rows_slice in offsets.items():
        block = rows[rows_slice]
        if name == "equations_of_motion":
            for i, q_name in enumerate(q_names):
                found.append(_worst(f"equations of motion ({q_name} row)", None, tc, block[i],
                                    0.0, threshold))
        elif name == "envelope":
            bound = limits.torque_max + limits.gamma0 * limits.n0
            for k, _ in enumerate(ENVELOPE_SIGNS):
                for i in range(3):
                    value = block[3 * k + i] * ROW_UNITS["envelope"]
                    # one-sided rows: only positive excess counts
                    found.append(_worst(f"torque–speed envelope, motor {i + 1}", "torque", tc,
                                        np.maximum(value, 0.0), bound, threshold))
        elif name == "speed":
            for i in range(3):
                found.append(_worst(f"motor speed n{i + 1} (rpm)", "speed", tc,
                                    block[i] * ROW_UNITS["speed"], limits.speed_max_rpm, threshold))
        elif name == "displacement":
            for i, key in enumerate(("dx", "dy")):
                found.append(_worst(f"elastic displacement {_SYMBOL[key]} (m)", key, tc,
                                    block[i] * ROW_UNITS["displacement"],
                                    getattr(limits, RELAXABLE[key]), threshold))
        elif name == "curvature":
            m_max = builder.curvature_max(limits)
            worst = np.argmax(np.max(np.abs(block), axis=1))
            found.append(_worst(f"curvature sample {worst} (stress)", "stress", tc,
                                block[worst] * ROW_UNITS["curvature"], m_max, threshold))
    # Dynamics (collocation) defects of the state polynomials: ẋ − f(x, u), scaled.
    span = float(t[-1] - t[0])
    if span > 0:
        xdot = node_derivatives(solution.mesh, x, span)
        f = np.vstack([u[:3], x[3 + builder.nq:], u[3:3 + builder.nq]]) \
            if u.shape[0] == 3 + builder.nq else None
        if f is not None:
            names = [*tau_names, *q_names, *qd_names]
            scale = np.maximum(np.max(np.abs(np.hstack([xdot, f])), axis=1), 1e-12)[:, None]
            defect = (xdot - f) / scale
            for i in np.argsort(-np.max(np.abs(defect[:, :-1]), axis=1))[:3]:
                found.append(_worst(f"dynamics of {names[i]} (collocation defect)", None,
                                    t[:-1], defect[i, :-1], 0.0, threshold))
    out = [v for v in found if v is not None]
    return sorted(out, key=lambda v: -v.relative)


def explain_failure(planner, result, *, top: int = EXPLAIN_TOP) -> str:
    """One line: why ``result`` (a PlanResult) failed, the worst constraints, and a hint.

    Empty when the plan succeeded.
    """
    if result.success:
        return ""
    if result.nlp_success:
        return result.failure_reason()
    violated = constraint_violations(planner, result.solution, limits=result.limits)
    near = constraint_violations(planner, result.solution, limits=result.limits,
                                 threshold=-ACTIVE_TOL)
    limits = [v.limit for v in near if v.limit is not None]
    parts = [f"the solve did not converge ({result.status})"]
    if violated:
        parts.append("most violated at the last iterate: "
                     + "; ".join(str(v) for v in violated[:top]))
    if limits:
        chosen = ", ".join(dict.fromkeys(limits))
        parts.append(f"limits at their bounds: {chosen}; hint: relax them "
                     f"(elastic_limits(..., relax={tuple(dict.fromkeys(limits))!r}) says by how "
                     "much), or allow more time")
    else:
        parts.append(f"hint: {result.solution.message}")
    return " — ".join(parts)


@dataclass(frozen=True, eq=False)
class ElasticResult:
    """The elastic-mode solve: how much each chosen limit must give.

    Attributes
    ----------
    factors : dict of str to float
        Slack ratio s_k ≥ 1 per relaxed limit (1: the limit need not change).
    limits : Limits
        The limits the elastic problem started from.
    solution : flexmotion.ocp.Solution
        The elastic problem's solution (parameters are the slack ratios).
    duration : float or None
        Fixed duration (s), or None for free time (then ``solution.final_time``).
    """

    factors: dict
    limits: object
    solution: object = field(repr=False)
    duration: float | None = None

    @property
    def success(self) -> bool:
        """The elastic problem converged (its factors are then meaningful)."""
        return bool(self.solution.success)

    def relaxed_limits(self, *, margin: float = RELAX_MARGIN):
        """The limits with each relaxed one multiplied by its factor × (1 + margin)."""
        changes = {RELAXABLE[k]: getattr(self.limits, RELAXABLE[k]) * s * (1.0 + margin)
                   for k, s in self.factors.items() if s > 1.0 + VIOLATION_TOL}
        return self.limits.replace(**changes)

    def summary(self) -> str:
        """One line per relaxed limit."""
        lines = []
        for key, s in self.factors.items():
            name = RELAXABLE[key]
            lines.append(f"{name}: × {s:.4g} ({getattr(self.limits, name):.4g} → "
                         f"{getattr(self.limits, name) * s:.4g})")
        status = "" if self.success else f" [elastic solve failed: {self.solution.status}]"
        return "; ".join(lines) + status


def _check_relax(relax, weights, builder) -> tuple[list[str], np.ndarray]:
    if isinstance(relax, str) or not isinstance(relax, Sequence) or not relax:
        raise ConfigError(f"`relax` must be a non-empty sequence of {sorted(RELAXABLE)}, "
                          f"got {relax!r}")
    names = list(dict.fromkeys(relax))
    for name in names:
        if name not in RELAXABLE:
            raise ConfigError(f"`relax` entry {name!r} is not a relaxable limit; valid: "
                              f"{sorted(RELAXABLE)}")
        if name in ("dx", "dy", "stress") and builder.robot.rigid:
            raise ConfigError(f"`relax` entry {name!r}: the rigid robot has no such limit")
    weights = {} if weights is None else weights
    if not isinstance(weights, Mapping):
        raise ConfigError(f"`weights` must map limit names to weights > 0, got {weights!r}")
    for key, value in weights.items():
        if key not in names:
            raise ConfigError(f"`weights` key {key!r} is not in `relax` = {names}")
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"`weights[{key!r}]` must be a finite number > 0, got {value!r}")
    return names, np.array([float(weights.get(n, 1.0)) for n in names])


def elastic_limits(planner, move, *, relax: Sequence[str] = ("dx", "dy"),
                   weights: Mapping[str, float] | None = None, limits=None,
                   duration: float | None = None) -> ElasticResult:
    """Solve ``move`` with slack on the chosen limits; report the factor each must give.

    The problem is the planner's point-to-point problem with every chosen limit
    |g_k| ≤ b_k replaced by |g_k| ≤ s_k·b_k, s_k ≥ 1 a static parameter, and the objective
    Σ w_k (s_k − 1) (plus ``TIME_WEIGHT``·t_f/T_quintic at free time). At the optimum,
    s_k is how much limit k must be relaxed for the move to be feasible (at ``duration``,
    or in the free-time box of the planner).

    Parameters
    ----------
    planner : Planner
    move : Move
    relax : sequence of str
        Keys of :data:`RELAXABLE`: ``torque`` (τ_max, also in the envelope),
        ``torque_rate`` (ū), ``speed`` (n_peak), ``stress``, ``dx``, ``dy``.
    weights : mapping, optional
        w_k per relaxed limit (default 1).
    limits : Limits, optional
        Default the planner's; for non-time objectives they must be the planner's.
    duration : float, optional
        Fixed move duration (s); default the planner objective's fixed duration, else free
        time.

    Returns
    -------
    ElasticResult

    Raises
    ------
    ConfigError
        Unknown limit names, bad weights or duration.
    WorkspaceError, SingularityError
        The move itself is not usable (no relaxation of limits helps).
    """
    builder = planner.problem_builder
    limits = planner.limits if limits is None else limits
    names, w = _check_relax(relax, weights, builder)
    if duration is None and planner.objective.fixed_time:
        duration = planner.objective.duration
    if duration is not None and not (isinstance(duration, int | float)
                                     and math.isfinite(duration) and duration > 0):
        raise ConfigError(f"`duration` must be a finite number of seconds > 0, got "
                          f"{duration!r}")
    planner.check_move(move)
    quintic = quintic_guess(planner.robot, planner.rigid_robot, move, limits,
                            duration=duration)
    base = builder.problem(move, limits, duration=quintic.duration)
    offsets = _row_offsets(builder)
    (robot_path,) = base.path_constraints
    lower, upper = np.array(robot_path.lower, float), np.array(robot_path.upper, float)
    m_max = builder.curvature_max(limits)

    # Each relaxed limit: (value rows in O(1) units as f(rows, x, u), its bound in those
    # units, and a constant part of the bound that is not scaled by s).
    pieces = []
    for name in names:
        if name == "torque":
            upper[offsets["envelope"]] = np.inf
            pieces.append(("envelope", lambda r, x, u: r[offsets["envelope"]],
                           limits.torque_max / ROW_UNITS["envelope"],
                           limits.gamma0 * limits.n0 / ROW_UNITS["envelope"], False))
            pieces.append(("tau", lambda r, x, u: x[:3] / SCALE_TAU,
                           limits.torque_max / SCALE_TAU, 0.0, True))
        elif name == "torque_rate":
            pieces.append(("u", lambda r, x, u: u[:3] / SCALE_TORQUE_RATE,
                           limits.torque_rate_max / SCALE_TORQUE_RATE, 0.0, True))
        elif name == "speed":
            lower[offsets["speed"]], upper[offsets["speed"]] = -np.inf, np.inf
            pieces.append(("speed", lambda r, x, u: r[offsets["speed"]],
                           limits.speed_max_rpm / ROW_UNITS["speed"], 0.0, True))
        elif name in ("dx", "dy"):
            row = offsets["displacement"].start + (0 if name == "dx" else 1)
            lower[row], upper[row] = -np.inf, np.inf
            pieces.append((name, lambda r, x, u, row=row: r[row:row + 1],
                           getattr(limits, RELAXABLE[name]) / ROW_UNITS["displacement"],
                           0.0, True))
        elif name == "stress":
            if "curvature" in offsets:
                lower[offsets["curvature"]], upper[offsets["curvature"]] = -np.inf, np.inf
                pieces.append(("curvature", lambda r, x, u: r[offsets["curvature"]],
                               m_max / ROW_UNITS["curvature"], 0.0, True))
            else:
                pieces.append(("m", lambda r, x, u: x[6:6 + 3] / ROW_UNITS["curvature"],
                               m_max / ROW_UNITS["curvature"], 0.0, True))
    owner = [names.index(_owner(piece[0], names)) for piece in pieces]

    def elastic_rows(x, u, t, p):
        rows = builder._rows(x, u, t, p)
        out = []
        for (_, value, bound, constant, symmetric), k in zip(pieces, owner, strict=True):
            g = value(rows, x, u)
            out.append(g - bound * p[k] - constant)  # g ≤ s·b (+ c)
            if symmetric:
                out.append(-g - bound * p[k] - constant)  # −g ≤ s·b
        return ca.vertcat(*out)

    relaxed_states = {"torque": set(builder.names[0]),
                      "stress": set(builder.names[1][3:]) if "curvature" not in offsets
                      else set()}
    free_states = set().union(*(relaxed_states.get(n, set()) for n in names))
    states = [dataclasses.replace(v, lower=-math.inf, upper=math.inf)
              if v.name in free_states else v for v in base.states]
    controls = [dataclasses.replace(v, lower=-math.inf, upper=math.inf)
                if "torque_rate" in names and v.name in ("u1", "u2", "u3") else v
                for v in base.controls]

    # Slack guess: what the quintic needs (it is the move at the guessed duration).
    guess = builder.guess(quintic, limits)
    x_q = quintic.states  # unclipped, unlike the guess
    u_q = (np.vstack([quintic.u, quintic.qdd]) if builder.formulation == "inverse"
           else quintic.u)
    rows_q = np.asarray(builder._constraint_functions.map(x_q.shape[1])(x_q, u_q))
    need = np.ones(len(names))
    for (_, value, bound, constant, symmetric), k in zip(pieces, owner, strict=True):
        g = np.asarray(value(rows_q, x_q, u_q))
        g = np.abs(g) if symmetric else g - constant
        need[k] = max(need[k], float(np.max(g)) / bound)
    need = np.minimum(need * (1.0 + RELAX_MARGIN), RELAX_MAX)

    n_elastic = sum(2 * np.asarray(v(rows_q, x_q, u_q)).shape[0] if sym
                    else np.asarray(v(rows_q, x_q, u_q)).shape[0]
                    for _, v, _, _, sym in pieces)
    paths = [dataclasses.replace(robot_path, lower=lower, upper=upper),
             ocp.PathConstraint("elastic", elastic_rows, np.full(n_elastic, -np.inf),
                                np.zeros(n_elastic), scale=np.ones(n_elastic))]
    parameters = [ocp.Variable(f"relax_{n}", 1.0, RELAX_MAX, scale=1.0, guess=float(g))
                  for n, g in zip(names, need, strict=True)]
    weights_dm = ca.DM(w)
    if duration is not None:
        final_time = ocp.FixedTime(float(duration))

        def mayer(x0, xf, t0, tf, p):
            return ca.dot(weights_dm, p - 1.0)
    else:
        final_time = base.final_time
        horizon = quintic.duration

        def mayer(x0, xf, t0, tf, p):
            return ca.dot(weights_dm, p - 1.0) + TIME_WEIGHT * (tf - t0) / horizon
    problem = dataclasses.replace(
        base, states=states, controls=controls, parameters=parameters,
        path_constraints=paths, final_time=final_time,
        objective=ocp.Objective(mayer=mayer),
    )
    options = planner.solver_options
    mesh = ocp.Mesh.uniform(planner.mesh_options.intervals, planner.mesh_options.degree)
    first_guess = dataclasses.replace(guess, parameters=need,
                                      final_time=None if duration is not None
                                      else quintic.duration)
    solver = ocp.Solver(problem, mesh, guess=first_guess, expand=planner.expand,
                        tolerance=options.tolerance, max_iterations=options.max_iterations,
                        objective_scale=1.0, ipopt_options=dict(options.ipopt))
    solution = solver.solve()
    factors = {n: float(s) for n, s in zip(names, np.asarray(solution.p).ravel(),
                                           strict=True)}
    return ElasticResult(factors=factors, limits=limits, solution=solution,
                         duration=duration)


def _owner(piece: str, names: list[str]) -> str:
    """The relaxed limit a slack piece belongs to."""
    return {"envelope": "torque", "tau": "torque", "u": "torque_rate",
            "curvature": "stress", "m": "stress"}.get(piece, piece)


def plan_with_retries(planner, move, *, factors: Sequence[float] = RETRY_FACTORS,
                      cross_check: float | None = CROSS_CHECK_FACTOR,
                      progress=None, **plan_options):
    """:meth:`Planner.plan`, retried from other quintic guesses when IPOPT fails.

    A failure with a status in ``RETRY_STATUSES`` (restoration failure, iteration limit,
    tiny steps, NaN) is retried from the quintic of duration factor × the estimate, in turn,
    until one converges. The problem is non-convex, so a retry may converge to another local
    minimum; every attempt is listed in ``result.guess["retries"]`` (and so in the summary).
    Fixed-time objectives are not retried (their guess does not depend on a duration).

    A minimum-time plan that converged at the first attempt is cross-checked: the initial
    mesh is solved again from the quintic of ``cross_check`` × the estimate (no
    verification, no refinement), and if that finds a t_f lower by more than
    ``CROSS_CHECK_RTOL`` the plan is redone warm-started from it
    (``result.guess["cross_check"]`` says what was found), unless the default's plan
    verifies and the redone one does not. On the moves of
    ``benchmarks/cold_start.py`` the default landed in a slower local minimum on one move of
    23 (0.35 %) at one version of the core and on another (16 %) at the next, both found by
    the shorter guess; it costs one cold solve of the initial mesh.

    Parameters
    ----------
    planner : Planner
    move : Move
    factors : sequence of float
        Guess durations relative to the quintic estimate, each > 0.
    cross_check : float or None
        Duration factor of the cross-check guess; None skips the cross-check.
    progress : callable, optional
    **plan_options
        Passed to :meth:`Planner.plan` (``limits``, ``refine``, ``verify``); not
        ``duration`` or ``guess``, which the retries set.

    Returns
    -------
    PlanResult
        The first converged attempt, else the last one.
    """
    for factor in factors:
        if not _is_factor(factor):
            raise ConfigError(f"`factors` must be finite numbers > 0, got {factor!r}")
    if cross_check is not None and not _is_factor(cross_check):
        raise ConfigError(f"`cross_check` must be a finite number > 0 or None, got "
                          f"{cross_check!r}")
    for key in ("duration", "guess"):
        if key in plan_options:
            raise ConfigError(f"plan_with_retries sets `{key}` itself; got {key}=...")
    report = (lambda message: None) if progress is None else progress
    result = planner.plan(move, progress=progress, **plan_options)
    estimate = result.guess.get("duration_s")
    attempts = [{"factor": 1.0, "status": result.status,
                 "iterations": result.solution.iterations}]
    for factor in factors:
        if (result.nlp_success or result.status not in RETRY_STATUSES
                or planner.objective.fixed_time or estimate is None):
            break
        report(f"retry: {result.status}; new quintic guess of {factor:g} × "
               f"{estimate * 1e3:.2f} ms")
        result = planner.plan(move, duration=factor * estimate, progress=progress,
                              **plan_options)
        attempts.append({"factor": factor, "status": result.status,
                         "iterations": result.solution.iterations})
    if len(attempts) == 1:
        if cross_check is not None:
            result = cross_check_minimum(planner, move, result, factor=cross_check,
                                         progress=progress, **plan_options)
        return result
    return dataclasses.replace(result, guess={**result.guess, "retries": attempts})


def _initial_mesh_t_f(result) -> float:
    """t_f of the last solve on the initial mesh before refinement and back-off (s)."""
    history = result.mesh_history
    rows = [h for h in history if h["kind"] in ("mesh", "time-box")
            and h["points"] == history[0]["points"] and h["intervals"] == history[0]["intervals"]]
    return float(rows[-1]["t_f_s"])


def _is_factor(value) -> bool:
    """A duration factor: a finite real number > 0 (not a bool)."""
    return (not isinstance(value, bool) and isinstance(value, int | float)
            and math.isfinite(value) and value > 0)


def cross_check_minimum(planner, move, result, *, factor: float = CROSS_CHECK_FACTOR,
                        progress=None, **plan_options):
    """Check a converged minimum-time plan against a second cold start (see
    :func:`plan_with_retries`); returns the plan, redone from the second start's solution if
    that reached a lower t_f, with ``guess["cross_check"]`` saying what was found.

    Plans that did not converge, fixed-time objectives and results without a guessed
    duration are returned unchanged. ``plan_options`` go to the redone
    :meth:`Planner.plan` (``limits``, ``refine``, ``verify``).
    """
    if not _is_factor(factor):
        raise ConfigError(f"`factor` must be a finite number > 0, got {factor!r}")
    if (not result.nlp_success or planner.objective.fixed_time
            or result.guess.get("duration_s") is None):
        return result
    report = (lambda message: None) if progress is None else progress
    return _cross_check(planner, move, result, factor, report, progress, plan_options)


def _cross_check(planner, move, result, factor, report, progress, plan_options):
    """Solve the initial mesh from a second quintic; redo the plan from it if it is faster."""
    estimate = result.guess["duration_s"]
    limits = plan_options.get("limits")
    other = planner.plan(move, limits=limits, duration=factor * estimate, refine=False,
                         verify=False)
    found = _initial_mesh_t_f(result)
    check = {"factor": factor, "status": other.status,
             "iterations": sum(h["iterations"] for h in other.mesh_history),
             "t_f_s": float(other.t_f_at_limits), "default_t_f_s": found, "adopted": False}
    if other.nlp_success and other.t_f_at_limits < found * (1.0 - CROSS_CHECK_RTOL):
        report(f"cross-check: the quintic of {factor:g} × {estimate * 1e3:.2f} ms reaches "
               f"t_f = {other.t_f_at_limits * 1e3:.4f} ms, below the default's "
               f"{found * 1e3:.4f} ms (another local minimum): planning from it")
        redone = planner.plan(move, guess=other.solution, progress=progress, **plan_options)
        # Never trade a verified plan for one that fails: a lower minimum of the initial mesh
        # is not necessarily one that holds its limits between nodes.
        if redone.nlp_success and (redone.success or not result.success):
            check["adopted"] = True
            result = redone
        else:
            report(f"cross-check: the plan from it {redone.failure_reason()}; keeping the "
                   "default's")
    else:
        report(f"cross-check: the quintic of {factor:g} × the estimate gives t_f = "
               f"{other.t_f_at_limits * 1e3:.4f} ms ({other.status}); the default's "
               f"{found * 1e3:.4f} ms stands")
    return dataclasses.replace(result, guess={**result.guess, "cross_check": check})
