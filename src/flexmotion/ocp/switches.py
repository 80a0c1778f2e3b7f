"""Bang-bang switches: detect them in a collocation solution and put mesh breakpoints on them.

A minimum-time solution whose control jumps between its bounds is smooth on every arc but not
across a switch. Inside a mesh interval the degree N - 1 control polynomial cannot jump, so
the NLP smears the switch over a point or two and the final time is only as accurate as the
switch is located; the GPOPS-II error estimate does not bound that error (a switch near a
point looks resolved). With a breakpoint exactly on every switch the control is smooth
(constant) on every interval and the collocation is spectrally accurate again.

Method
------
Detection follows Agamawi, Hager & Rao, "Mesh refinement method for solving bang-bang
optimal control problems using direct collocation" (AIAA SciTech 2020, arXiv:1905.11895):
a control can be bang-bang only where the Hamiltonian is linear in it, checked here
symbolically (the dynamics and the running cost are affine in that control); a switch is a
change between runs of collocation points at opposite bounds, with at most
``MAX_TRANSITION_POINTS`` points in between.

Location differs from that paper. Its switch times are the roots of the switching function
``H_u = L_u + lambda^T f_u`` built from the LGR costates; on the two-mass-spring problem those
roots were 1e-2 off on the 7 x 10 mesh and still 2e-4 off with breakpoints on the switches
(the costate estimate is least accurate next to a switch). Here the switch is read from the
control itself as its *impulse-equivalent* time: the LGR quadrature weights ``w_p`` of the
collocation points tile the horizon, so point p owns a stretch of length ``w_p`` and

    t_s = C_a + sum_{p=a}^{b} w_p (u_p - u_after) / (u_before - u_after),

with ``C_a`` the start of point a's stretch and a..b the points from the middle of the run
before to the middle of the run after. That is the switch of a clean bang-bang control with
the same integral as the one the collocated dynamics see, and it is exact on a clean switch:
a switch that already sits on a breakpoint reads as that breakpoint. Refinement
(:func:`flexmotion.ocp.refine.solve_adaptive`) moves a breakpoint to the estimate (or inserts
one) and re-solves until no estimate moves by more than a tolerance: the iteration of the
nonsmoothness location of Liu, Hager & Rao (J. Franklin Inst. 352, 2015), driven to a fixed
point instead of the switch-time variables of Agamawi et al., which would need the
transcription to change.

Grading. The NLP's solutions are bang-bang *at the collocation points* (like a linear
program's, with few fractional values), so it moves a switch by whole stretches ``w_p``. Next
to coarse points a misplaced breakpoint can therefore be a fixed point: a pendulum swing-up
(|u| <= 0.5) stopped 2e-2 s off its first switch and 4e-4 s off in t_f. :func:`place_switches`
grades the mesh geometrically towards each switch until the points next to it own at most a
given resolution, which bounds that dead zone; refinement takes the grading out again once
the switches have settled.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from flexmotion.errors import ConfigError
from flexmotion.ocp.collocation import lgr_weights
from flexmotion.ocp.mesh import Mesh
from flexmotion.ocp.problem import Explicit, Problem, _as_list

__all__ = [
    "BREAKPOINT_ATOL",
    "GRADING_RATIO",
    "MAX_TRANSITION_POINTS",
    "SATURATION_FRACTION",
    "SNAP_FRACTION",
    "TRANSITION_FRACTION",
    "Switch",
    "affine_controls",
    "locate_switches",
    "place_switches",
    "switch_intervals",
    "switch_offsets",
    "switch_resolution",
]

SATURATION_FRACTION = 0.05  # a control this close to a bound (of its range) is at the bound
MAX_TRANSITION_POINTS = 3  # at most this many points between two bang arcs: a switch, not a ramp
TRANSITION_FRACTION = 0.05  # ... or more points, but lasting at most this much of either arc
MIN_ARC_POINTS = 2  # an arc needs this many points at its bound (one point may be ringing)
SNAP_FRACTION = 0.25  # a breakpoint this close (of the interval) to a switch is moved onto it
GRADING_RATIO = 0.1  # each grading interval next to a switch is this much narrower
BREAKPOINT_ATOL = 1e-12  # positions this close are one breakpoint (meshes store fractions)
MIN_GRADING_WIDTH = 1e3 * BREAKPOINT_ATOL  # no grading interval narrower than this


@dataclass(frozen=True)
class Switch:
    """One switch of a bang-bang control.

    Attributes
    ----------
    control : int
        Index of the control.
    time : float
        Impulse-equivalent switching time.
    position : float
        The same as a normalised mesh position ``s`` in [0, 1].
    before, after : float
        The bounds the control switches from and to.
    """

    control: int
    time: float
    position: float
    before: float
    after: float


def _affine(expression: ca.SX, u: ca.SX) -> np.ndarray:
    """Which entries of ``u`` the expression is affine in, shape (n_u,)."""
    slope = ca.jacobian(expression, u)
    return np.array([not ca.depends_on(slope[:, j], u) for j in range(u.numel())], dtype=bool)


@lru_cache(maxsize=64)
def _affine_cached(problem: Problem) -> tuple[bool, ...]:
    # Problem compares by identity, so the cache holds one entry per problem object.
    x = ca.SX.sym("x", problem.n_x)
    u = ca.SX.sym("u", problem.n_u)
    t = ca.SX.sym("t")
    p = ca.SX.sym("p", problem.n_p)
    if isinstance(problem.dynamics, Explicit):
        parts = [ca.vertcat(*_as_list(problem.dynamics.function(x, u, t, p)))]
        constant = []
    else:
        xd = ca.SX.sym("xd", problem.n_x)
        residual = ca.vertcat(*_as_list(problem.dynamics.residual(x, xd, u, t, p)))
        # xdot = f solves r(x, xdot, u) = 0: affine in u when r is and r_xdot is free of u.
        parts, constant = [residual], [ca.jacobian(residual, xd)]
    if problem.objective.lagrange is not None:
        parts.append(ca.vertcat(*_as_list(problem.objective.lagrange(x, u, t, p))))
    affine = np.ones(problem.n_u, dtype=bool)
    for part in parts:
        affine &= _affine(part, u)
    for part in constant:
        affine &= np.array([not ca.depends_on(part, u[j]) for j in range(problem.n_u)])
    return tuple(bool(a) for a in affine)


def affine_controls(problem: Problem) -> np.ndarray:
    """Controls the Hamiltonian is linear in (dynamics and running cost affine in them).

    Only these can be bang-bang (Agamawi, Hager & Rao 2020): where ``H`` is strictly convex
    in a control, the minimising control is continuous wherever the state and costate are.

    Returns
    -------
    ndarray of bool, shape (n_u,)
    """
    if not isinstance(problem, Problem):
        raise ConfigError(f"`problem` must be a Problem, got {type(problem).__name__}")
    return np.array(_affine_cached(problem), dtype=bool)


def _arcs(labels: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Runs of equal nonzero labels: (label, first, last, count), interior points skipped.

    Two runs of the same label separated by interior points are one run (a dip, not a switch).
    """
    runs: list[list[int]] = []
    for index in np.flatnonzero(labels):
        label = int(labels[index])
        if runs and runs[-1][0] == label:
            runs[-1][2] = int(index)
            runs[-1][3] += 1
        else:
            runs.append([label, int(index), int(index), 1])
    return [tuple(run) for run in runs]


def locate_switches(
    problem: Problem,
    mesh: Mesh,
    t: np.ndarray,
    u: np.ndarray,
) -> tuple[Switch, ...]:
    """Switches of the bang-bang controls of a collocation solution, in time order.

    A switch needs: a control the Hamiltonian is linear in (:func:`affine_controls`) with
    finite bounds; at least ``MIN_ARC_POINTS`` collocation points within
    ``SATURATION_FRACTION`` of one bound, then as many at the other bound, with at most
    ``MAX_TRANSITION_POINTS`` points in between, or more that last at most
    ``TRANSITION_FRACTION`` of the shorter arc. Its time is the impulse-equivalent switch
    of the module docstring.

    Parameters
    ----------
    problem : Problem
    mesh : Mesh
    t : ndarray, shape (n_nodes,)
        Node times of the solution.
    u : ndarray, shape (n_u, n_points) or (n_u, n_nodes)
        Controls at the collocation points (a final-node column is ignored).

    Returns
    -------
    tuple of Switch
    """
    t = np.asarray(t, dtype=float)
    u = np.atleast_2d(np.asarray(u, dtype=float))
    if t.shape != (mesh.n_nodes,) or u.shape[0] != problem.n_u or u.shape[1] < mesh.n_points:
        raise ConfigError(
            f"`t` and `u` must have shapes ({mesh.n_nodes},) and ({problem.n_u}, "
            f"{mesh.n_points}) for this mesh, got {t.shape} and {u.shape}"
        )
    if problem.n_u == 0:
        return ()
    u = u[:, : mesh.n_points]
    t0, span = float(t[0]), float(t[-1] - t[0])
    weights = span * mesh.quadrature_weights  # each point owns a stretch of this length
    starts = t0 + np.concatenate([[0.0], np.cumsum(weights)[:-1]])
    switches = []
    for c in np.flatnonzero(affine_controls(problem)):
        lower, upper = problem.controls[c].lower, problem.controls[c].upper
        if not (np.isfinite(lower) and np.isfinite(upper) and upper > lower):
            continue
        margin = SATURATION_FRACTION * (upper - lower)
        labels = np.where(u[c] >= upper - margin, 1, np.where(u[c] <= lower + margin, -1, 0))
        arcs = _arcs(labels)
        for before, after in zip(arcs[:-1], arcs[1:], strict=True):
            if before[3] < MIN_ARC_POINTS or after[3] < MIN_ARC_POINTS:
                continue
            gap = after[1] - before[2] - 1
            # Graded intervals next to a switch hold many points of tiny stretch, where the
            # control is free to leave its bound (IPOPT's barrier, the switching function ~0).
            lasting = np.sum(weights[before[2] + 1 : after[1]])
            arcs_last = min(
                np.sum(weights[before[1] : before[2] + 1]), np.sum(weights[after[1] : after[2] + 1])
            )
            if gap > MAX_TRANSITION_POINTS and lasting > TRANSITION_FRACTION * arcs_last:
                continue
            high, low = (upper, lower) if before[0] > 0 else (lower, upper)
            first = (before[1] + before[2] + 1) // 2  # the middle of each arc
            last = (after[1] + after[2]) // 2
            fraction = np.clip((u[c, first : last + 1] - low) / (high - low), 0.0, 1.0)
            time = starts[first] + float(weights[first : last + 1] @ fraction)
            position = (time - t0) / span if span > 0 else 0.0
            switches.append(Switch(int(c), time, float(position), float(high), float(low)))
    return tuple(sorted(switches, key=lambda s: s.time))


def _end_stretches(breakpoints, degrees, m: int) -> tuple[float, float]:
    """Stretches of the last point before and the first point after breakpoint m (in s)."""
    left = right = 0.0
    if m > 0:
        left = (breakpoints[m] - breakpoints[m - 1]) * lgr_weights(degrees[m - 1])[-1] / 2
    if m < len(degrees):
        right = (breakpoints[m + 1] - breakpoints[m]) * lgr_weights(degrees[m])[0] / 2
    return left, right


def place_switches(
    mesh: Mesh,
    positions,
    *,
    snap: float = SNAP_FRACTION,
    resolution: float | None = None,
    degree: int = 3,
    ratio: float = GRADING_RATIO,
) -> Mesh:
    """Put a breakpoint on every given position and grade the mesh towards it.

    For a position inside interval k, the nearer end of k is moved onto it when the distance
    is at most ``snap`` of the interval's width (a breakpoint placed on this switch before,
    which the new estimate has moved a little); otherwise interval k is split there, both
    parts keeping its degree. A breakpoint is moved for one position only, and the horizon
    ends never move.

    With ``resolution``, the intervals on both sides are then split geometrically (each new
    one ``ratio`` of its neighbour's width, ``degree`` points) until the points next to the
    switch own stretches of at most ``resolution``. The NLP places a switch between two
    collocation points (its solutions are bang-bang at the points, with few fractional
    values), so next to a breakpoint it cannot move the switch by less than those stretches:
    a coarse neighbour would let a misplaced breakpoint look settled.

    Parameters
    ----------
    mesh : Mesh
    positions : array_like, shape (n_switches,)
        Normalised positions ``s`` in (0, 1).
    snap : float
        In [0, 0.5).
    resolution : float, optional
        Largest stretch (fraction of the horizon) of the points next to a switch.
    degree : int
        Points of the grading intervals.
    ratio : float
        Width of each grading interval relative to the one it splits, in (0, 0.5].

    Returns
    -------
    Mesh
        The same object when nothing changed.
    """
    if not (isinstance(snap, int | float) and 0 <= snap < 0.5):
        raise ConfigError(f"`snap` must be a number in [0, 0.5), got {snap!r}")
    if not (isinstance(ratio, int | float) and 0 < ratio <= 0.5):
        raise ConfigError(f"`ratio` must be a number in (0, 0.5], got {ratio!r}")
    if resolution is not None and not (isinstance(resolution, int | float) and resolution > 0):
        raise ConfigError(f"`resolution` must be None or a number > 0, got {resolution!r}")
    b = mesh.breakpoints.tolist()
    d = list(mesh.degrees)
    placed: set[float] = set()
    for s in np.sort(np.asarray(positions, dtype=float).ravel()):
        if not 0 < s < 1:
            continue
        s = float(s)
        close = [x for x in b if abs(x - s) <= BREAKPOINT_ATOL]
        if close:
            s = close[0]
        else:
            k = int(np.searchsorted(b, s, side="right")) - 1
            width = b[k + 1] - b[k]
            ends = [m for m in (k, k + 1) if 0 < m < len(b) - 1 and b[m] not in placed]
            near = min(ends, key=lambda m: abs(b[m] - s), default=None)
            if near is not None and abs(b[near] - s) <= snap * width:
                b[near] = s
            else:
                b.insert(k + 1, s)
                d.insert(k + 1, d[k])
        placed.add(s)
        if resolution is None:
            continue
        m = b.index(s)
        # Grade to the left, then to the right (never below what a Mesh can hold apart).
        while (
            m > 0
            and _end_stretches(b, d, m)[0] > resolution
            and ratio * (s - b[m - 1]) > MIN_GRADING_WIDTH
        ):
            b.insert(m, s - ratio * (s - b[m - 1]))
            d.insert(m, degree)
            m += 1
        while (
            m < len(d)
            and _end_stretches(b, d, m)[1] > resolution
            and ratio * (b[m + 1] - s) > MIN_GRADING_WIDTH
        ):
            b.insert(m + 1, s + ratio * (b[m + 1] - s))
            d.insert(m + 1, d[m])
            d[m] = degree
    if b == mesh.breakpoints.tolist() and tuple(d) == mesh.degrees:
        return mesh
    return Mesh.from_breakpoints(b, d)


def switch_resolution(mesh: Mesh, switches) -> np.ndarray:
    """Largest stretch of the points next to each switch's nearest breakpoint (of the horizon).

    How far the NLP can move that switch at the least: a switch has settled when both its
    offset (:func:`switch_offsets`) and this are within the switch tolerance.

    Returns
    -------
    ndarray, shape (n_switches,)
    """
    positions = np.array([s.position for s in switches], dtype=float)
    b = mesh.breakpoints
    out = np.empty(positions.size)
    for i, s in enumerate(positions):
        m = int(np.argmin(np.abs(b - s)))
        out[i] = max(_end_stretches(b, mesh.degrees, m))
    return out


def switch_offsets(mesh: Mesh, switches) -> np.ndarray:
    """Distance of each switch from its nearest breakpoint, as a fraction of the horizon.

    Parameters
    ----------
    mesh : Mesh
    switches : sequence of Switch

    Returns
    -------
    ndarray, shape (n_switches,)
    """
    positions = np.array([s.position for s in switches], dtype=float)
    if positions.size == 0:
        return positions
    return np.min(np.abs(positions[:, None] - mesh.breakpoints[None, :]), axis=1)


def switch_intervals(mesh: Mesh, positions, *, snap: float = SNAP_FRACTION) -> np.ndarray:
    """Intervals :func:`place_switches` changes for these positions, as a boolean mask.

    The interval holding each position and, when its nearer end is within ``snap`` of it
    (that end will move), the interval on the other side of that end.

    Returns
    -------
    ndarray of bool, shape (n_intervals,)
    """
    mask = np.zeros(mesh.n_intervals, dtype=bool)
    b = mesh.breakpoints
    for s in np.asarray(positions, dtype=float).ravel():
        k = int(mesh.locate(s))
        mask[k] = True
        width = b[k + 1] - b[k]
        if s - b[k] <= snap * width and k > 0:
            mask[k - 1] = True
        if b[k + 1] - s <= snap * width and k + 1 < mesh.n_intervals:
            mask[k + 1] = True
    return mask
