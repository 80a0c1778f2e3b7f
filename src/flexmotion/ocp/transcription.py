"""Multi-interval LGR transcription of a :class:`Problem` on a :class:`Mesh` into an NLP.

The decision vector (see :class:`Layout`) holds, each divided by its scale, the initial and
final times, the static parameters, the states X at all n_nodes = n_points + 1 nodes, when
*lifted* the state derivatives V at the n_points collocation points, and the controls U
there. With t = t0 + (tf − t0)·s on the normalised node positions s, φ_k the width fraction of
interval k and D the block-diagonal Radau differentiation matrix (n_points × n_nodes, each
block N_k × (N_k + 1) sharing its end node with the next block), the constraints read

    collocation   X·Dᵀ − (tf − t0)·F(X, U, T, p)·diag(φ/2) = 0    without V (Radau defects)
    collocation   X·Dᵀ − (tf − t0)·V·diag(φ/2) = 0                 with V, and
    dynamics      r(X, V, U, T, p) = 0   (r = V − f for explicit dynamics)
    path          g_lo ≤ g(X, U, T, p) ≤ g_hi
    boundary      b_lo ≤ b(x0, xf, t0, tf, p) ≤ b_hi
    objective     Φ(x0, xf, t0, tf, p) + (tf − t0)·Σ_i ω_i·L(x_i, u_i, t_i, p)

with ω the mesh quadrature weights on [0, 1] (Garg et al., Automatica 46, 2010; Patterson &
Rao, ACM TOMS 41, 2014, §3). Either way every nonlinear term depends on the variables of one
point only (plus t0, tf, p). V is needed for implicit dynamics (else ∂r/∂ẋ chains through D).
For explicit dynamics it doubles the NLP but keeps the nonlinearity of f in the states apart
from the bilinear (tf − t0)·V term ("lifting", Albersmeyer & Diehl, SIAM J. Optim. 20, 2010):
a pendulum swing-up took 33 IPOPT iterations lifted against 127 with the Radau defects, while
dynamics linear in the states took as many or fewer iterations without V, at half the size.
So ``state_derivatives="auto"`` lifts V for implicit dynamics and for explicit f with a
structurally nonzero ∂²f/∂x², and writes the Radau defects otherwise (docs/ocp.md has the
measurements). Sharing the interval end node makes the state continuous.

All nonlinear terms come from one per-point SX Function mapped over the collocation points
with ``Function.map``. With ``derivatives="structured"`` (default) its Jacobian and the
Hessian of its weighted outputs are built symbolically *per point* (small SX Functions), mapped,
and scattered into the NLP's sparse Jacobian and upper-triangular Hessian of the Lagrangian by
constant sparse matrices (:mod:`flexmotion.ocp.derivatives`), which IPOPT receives as
``jac_g``/``hess_lag``; with
``derivatives="casadi"`` CasADi differentiates the whole NLP (``expand`` picks SX or MX).

Scaling (Betts, *Practical Methods for Optimal Control*, SIAM 2010, §4.8): every variable is
divided by a scale (from its bounds, else the guess; ``Variable(scale=…)`` overrides), V by
x-scale / time span, collocation rows by the state scales, dynamics rows (with V) by
max_j |∂r_i/∂ẋ_j|·(V scale)_j at the guess (``Implicit(scale=…)`` overrides), path and
boundary rows by their largest finite bound (else their size at the guess), and the objective
by its magnitude at the guess. Scales are fixed when the NLP is built; everything else numeric
enters as bounds (:meth:`Transcription.bounds`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np

from flexmotion.errors import ConfigError
from flexmotion.ocp import collocation
from flexmotion.ocp.control_degree import ControlRows, control_rows
from flexmotion.ocp.derivatives import (
    COMPILE_DERIVATIVES,
    gather,
    mapped,
    per_point_derivatives,
    structured_derivatives,
)
from flexmotion.ocp.layout import Layout, Scales
from flexmotion.ocp.mesh import Mesh
from flexmotion.ocp.problem import Explicit, Problem, _as_list

__all__ = ["DERIVATIVES", "STATE_DERIVATIVES", "Layout", "Scales", "Transcription", "transcribe"]

DERIVATIVES = ("structured", "casadi")
STATE_DERIVATIVES = ("auto", "lifted", "eliminated")
TINY_SCALE = 1e-12  # Magnitudes below this are treated as zero when choosing a scale.


def _auto_scale(lower, upper, values) -> float:
    """Largest finite bound magnitude, else largest |value|, else 1."""
    if np.isfinite(lower) and np.isfinite(upper):
        m = max(abs(lower), abs(upper))
        if m > TINY_SCALE:
            return float(m)
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    m = float(np.max(np.abs(v))) if v.size else 0.0
    return m if m > TINY_SCALE else 1.0


def _column(expr, what: str) -> ca.SX:
    try:
        parts = [e if isinstance(e, ca.SX) else ca.SX(e) for e in _as_list(expr)]
        return ca.vertcat(*[ca.vec(e) for e in parts]) if parts else ca.SX(0, 1)
    except (TypeError, NotImplementedError, RuntimeError) as exc:
        raise ConfigError(f"{what} must return CasADi SX expressions: {exc}") from exc


def _check_bound_size(c, rows: int) -> None:
    for name in ("lower", "upper", "scale"):
        value = getattr(c, name)
        if value is None:
            continue
        size = np.atleast_1d(np.asarray(value, dtype=float)).size
        if size not in (1, rows):
            raise ConfigError(
                f"{type(c).__name__} {c.name!r}: `{name}` has {size} entries, but `function` "
                f"returns {rows} rows (give a scalar or {rows} values)"
            )


def _rows(value, rows: int) -> np.ndarray:
    return np.broadcast_to(np.atleast_1d(np.asarray(value, dtype=float)), (rows,)).copy()


@dataclass(frozen=True)
class _UserFunctions:
    point: ca.Function  # (x, v, u, t, p) -> (dyn, path, lag), unscaled
    rhs: ca.Function | None  # (x, u, t, p) -> f for explicit dynamics, else None
    nonlinear_in_states: bool  # explicit f with a structurally nonzero ∂²f/∂x²
    dyn_jacobian: ca.Function  # (x, v, u, t, p) -> ∂dyn/∂v
    boundary: ca.Function  # (x0, xf, t0, tf, p) -> (b, mayer)
    path_rows: list
    boundary_rows: list


def _user_functions(problem: Problem) -> _UserFunctions:
    """Evaluate the user callables once on SX symbols; check the sizes they return."""
    nx = problem.n_x
    x, v = ca.SX.sym("x", nx), ca.SX.sym("v", nx)
    u, t, p = ca.SX.sym("u", problem.n_u), ca.SX.sym("t"), ca.SX.sym("p", problem.n_p)
    rhs, nonlinear = None, False
    if isinstance(problem.dynamics, Explicit):
        f = _column(problem.dynamics.function(x, u, t, p), "dynamics")
        if f.numel() != nx:
            raise ConfigError(f"`dynamics` must return {nx} rows (one per state), got {f.shape}")
        dyn = v - f
        rhs = ca.Function("rhs", [x, u, t, p], [f])
        nonlinear = ca.jacobian(ca.jacobian(f, x), x).nnz() > 0
    else:
        dyn = _column(problem.dynamics.residual(x, v, u, t, p), "dynamics (implicit residual)")
        if dyn.numel() != nx:
            raise ConfigError(
                f"`dynamics` residual must return {nx} rows (one per state), got {dyn.shape}"
            )
    path, path_rows = [], []
    for c in problem.path_constraints:
        g = _column(c.function(x, u, t, p), f"path constraint {c.name!r}")
        _check_bound_size(c, g.numel())
        path.append(g)
        path_rows.append(g.numel())
    lag = ca.SX(1, 1)
    if problem.objective.lagrange is not None:
        lag = _column(problem.objective.lagrange(x, u, t, p), "objective lagrange")
        if lag.numel() != 1:
            raise ConfigError(f"objective `lagrange` must return a scalar, got {lag.shape}")
    x0, xf, t0, tf = ca.SX.sym("x0", nx), ca.SX.sym("xf", nx), ca.SX.sym("t0"), ca.SX.sym("tf")
    bounds, boundary_rows = [], []
    for c in problem.boundary_constraints:
        b = _column(c.function(x0, xf, t0, tf, p), f"boundary constraint {c.name!r}")
        _check_bound_size(c, b.numel())
        bounds.append(b)
        boundary_rows.append(b.numel())
    mayer = ca.SX(1, 1)
    if problem.objective.mayer is not None:
        mayer = _column(problem.objective.mayer(x0, xf, t0, tf, p), "objective mayer")
        if mayer.numel() != 1:
            raise ConfigError(f"objective `mayer` must return a scalar, got {mayer.shape}")
    args = [x, v, u, t, p]
    return _UserFunctions(
        point=ca.Function("point", args, [dyn, ca.vertcat(*path) if path else ca.SX(0, 1), lag]),
        rhs=rhs,
        nonlinear_in_states=nonlinear,
        dyn_jacobian=ca.Function("dyn_v", args, [ca.jacobian(dyn, v)]),
        boundary=ca.Function(
            "boundary",
            [x0, xf, t0, tf, p],
            [ca.vertcat(*bounds) if bounds else ca.SX(0, 1), mayer],
        ),
        path_rows=path_rows,
        boundary_rows=boundary_rows,
    )


def _constraint_scales(constraints, rows, values) -> np.ndarray:
    """Row scales: override, else largest finite |bound|, else max |value at the guess|, else 1."""
    out, offset = [], 0
    for c, r in zip(constraints, rows, strict=True):
        if c.scale is not None:
            out.append(_rows(c.scale, r))
        else:
            lo, hi = _rows(c.lower, r), _rows(c.upper, r)
            bound = np.maximum(
                np.where(np.isfinite(lo), np.abs(lo), 0.0),
                np.where(np.isfinite(hi), np.abs(hi), 0.0),
            )
            if values is not None:
                seen = np.max(np.abs(values[offset : offset + r]), axis=1)
                bound = np.where(bound > TINY_SCALE, bound, seen)
            out.append(np.where(bound > TINY_SCALE, bound, 1.0))
        offset += r
    return np.concatenate(out) if out else np.zeros(0)


def _radau_matrix(mesh: Mesh) -> np.ndarray:
    """Global D, shape (n_points, n_nodes): the interval blocks on the shared nodes."""
    dense = np.zeros((mesh.n_points, mesh.n_nodes))
    for k, n in enumerate(mesh.degrees):
        o = int(mesh.offsets[k])
        dense[o : o + n, o : o + n + 1] = collocation.lgr_differentiation_matrix(n)
    return dense


def _guess_derivative(mesh: Mesh, x: np.ndarray, span: float) -> np.ndarray:
    """V guess: the derivative of the guessed state polynomials at the collocation points."""
    frac = np.asarray(mesh.fractions)[mesh.point_interval]
    return x @ _radau_matrix(mesh).T * (2.0 / (frac * span))


@dataclass(frozen=True)
class Transcription:
    """The NLP of one problem structure on one mesh, and how to read numbers into it.

    Attributes
    ----------
    nlp : dict
        ``{"x": w, "f": J/s_J, "g": g}`` in MX; g = [vec(Φ) (n_phi·n_points), b (n_b), the
        control-degree rows (``controls.count``)] with Φ's rows per point = (collocation n_x,
        dynamics n_x when V is lifted, path n_g), all scaled.
    options : dict
        nlpsol options that go with it (custom ``jac_g``/``hess_lag``/``grad_f``, ``expand``).
    layout : Layout
    scales : Scales
    point : Function
        Unscaled per-point (x, v, u, t, p) -> (dynamics residual, path, lagrange) (SX inside).
    controls : ControlRows
        The linear rows of controls of lower degree (:mod:`flexmotion.ocp.control_degree`).
    g_evaluated : MX
        ``nlp["g"]`` as IPOPT evaluates it: the per-point rows through their compiled copy
        when the derivatives are compiled (the same numbers, 3.6 → 1.7 ms at 467 points),
        else ``nlp["g"]`` itself. ``nlp["g"]`` stays symbolic, so CasADi can differentiate it.
    """

    problem_structure: tuple
    mesh: Mesh
    nlp: dict
    options: dict
    layout: Layout
    scales: Scales
    point: ca.Function
    path_rows: list
    boundary_rows: list
    controls: ControlRows
    g_evaluated: ca.MX

    @property
    def n_dynamics_rows(self) -> int:
        """Dynamics rows per point: n_x when V is lifted, else 0."""
        return self.layout.n_x if self.layout.lifted else 0

    @property
    def n_phi(self) -> int:
        """Constraint rows per collocation point."""
        return self.layout.n_x + self.n_dynamics_rows + sum(self.path_rows)

    def point_rows(self, lam_g) -> np.ndarray:
        """The per-point block of a g-sized vector as (n_phi, n_points)."""
        n = self.n_phi * self.layout.n_points
        return np.asarray(lam_g, dtype=float).ravel()[:n].reshape(self.layout.n_points, -1).T

    def bounds(self, problem: Problem) -> tuple[np.ndarray, ...]:
        """lbx, ubx, lbg, ubg (scaled) from the numbers in ``problem``.

        ``problem`` must have the structure this transcription was built for.
        """
        lay, sc, n_pts = self.layout, self.scales, self.layout.n_points
        t0, tf = problem.initial_time, problem.final_time
        xlo = np.repeat([[v.lower] for v in problem.states], lay.n_nodes, axis=1)
        xhi = np.repeat([[v.upper] for v in problem.states], lay.n_nodes, axis=1)
        xlo[:, 0], xhi[:, 0] = problem.boundary_bounds("initial")
        xlo[:, -1], xhi[:, -1] = problem.boundary_bounds("final")
        ones = np.ones((1, n_pts))
        ulo = np.array([v.lower for v in problem.controls]).reshape(-1, 1) * ones
        uhi = np.array([v.upper for v in problem.controls]).reshape(-1, 1) * ones
        vinf = np.full((lay.n_x, n_pts), np.inf)
        plo = np.array([v.lower for v in problem.parameters])
        phi = np.array([v.upper for v in problem.parameters])
        wscale = sc.variables(lay)
        lbx = lay.pack(t0.lower, tf.lower, plo, xlo, -vinf, ulo) / wscale
        ubx = lay.pack(t0.upper, tf.upper, phi, xhi, vinf, uhi) / wscale
        n_eq = lay.n_x + self.n_dynamics_rows
        lo_pt, hi_pt = [np.zeros(n_eq)], [np.zeros(n_eq)]
        for c, r in zip(problem.path_constraints, self.path_rows, strict=True):
            lo_pt.append(_rows(c.lower, r))
            hi_pt.append(_rows(c.upper, r))
        spt = np.concatenate([np.ones(n_eq), sc.path])
        glo = [np.tile(np.concatenate(lo_pt) / spt, n_pts)]
        ghi = [np.tile(np.concatenate(hi_pt) / spt, n_pts)]
        for c, r in zip(problem.boundary_constraints, self.boundary_rows, strict=True):
            glo.append(_rows(c.lower, r))
            ghi.append(_rows(c.upper, r))
        lbg, ubg = np.concatenate(glo), np.concatenate(ghi)
        nb = sum(self.boundary_rows)
        if nb:
            lbg[-nb:] /= sc.boundary
            ubg[-nb:] /= sc.boundary
        zeros = np.zeros(self.controls.count)
        return lbx, ubx, np.concatenate([lbg, zeros]), np.concatenate([ubg, zeros])


def transcribe(
    problem: Problem,
    mesh: Mesh,
    *,
    guess: dict,
    derivatives: Literal["structured", "casadi"] = "structured",
    expand: bool = True,
    threads: int = 1,
    objective_scale: float | None = None,
    state_derivatives: Literal["auto", "lifted", "eliminated"] = "auto",
    compile_derivatives: Literal["auto", "prefetch", "never"] = "auto",
) -> Transcription:
    """Build the NLP of ``problem`` on ``mesh``.

    Parameters
    ----------
    problem : Problem
    mesh : Mesh
    guess : dict
        Unscaled guess: t0, tf (float), p (n_p,), x (n_x, n_nodes), u (n_u, n_points); it
        sets the automatic scales.
    derivatives : {"structured", "casadi"}
        Per-point symbolic derivatives scattered into the NLP's (default, fast to build and
        evaluate), or CasADi's AD of the whole NLP.
    expand : bool
        With ``derivatives="casadi"``: expand the NLP to SX (else differentiate in MX).
    threads : int
        Evaluate the mapped per-point functions on this many threads (1 = serially).
    objective_scale : float, optional
        Divide the objective by this instead of its magnitude at the guess.
    state_derivatives : {"auto", "lifted", "eliminated"}
        Whether the state derivatives V are NLP variables. "auto": for implicit dynamics and
        for explicit dynamics nonlinear in the states; "lifted" / "eliminated" force it for
        explicit dynamics (implicit dynamics are always lifted).
    compile_derivatives : {"auto", "prefetch", "never"}
        With ``derivatives="structured"``: when the per-point Jacobian and Hessian run as C.
        "auto": compiled (or loaded from the disk cache of :mod:`flexmotion.ocp.compiled`)
        when points × Hessian instructions exceed ``JIT_MIN_WORK``, and loaded from the disk
        cache on smaller meshes when a library is there already; "prefetch": the same, and a
        smaller mesh without a cached library starts compiling it in the background (gcc in
        a subprocess) for a later, larger mesh, which waits for it; "never": CasADi's
        virtual machine. Without a C compiler all three run the virtual machine.

    Returns
    -------
    Transcription
    """
    if not isinstance(problem, Problem):
        raise ConfigError(f"`problem` must be a Problem, got {type(problem).__name__}")
    if not isinstance(mesh, Mesh):
        raise ConfigError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ConfigError(f"`threads` must be an integer ≥ 1, got {threads!r}")
    if derivatives not in DERIVATIVES:
        raise ConfigError(f"`derivatives` must be one of {DERIVATIVES}, got {derivatives!r}")
    if state_derivatives not in STATE_DERIVATIVES:
        raise ConfigError(
            f"`state_derivatives` must be one of {STATE_DERIVATIVES}, got {state_derivatives!r}"
        )
    if compile_derivatives not in COMPILE_DERIVATIVES:
        raise ConfigError(
            f"`compile_derivatives` must be one of {COMPILE_DERIVATIVES}, "
            f"got {compile_derivatives!r}"
        )
    user = _user_functions(problem)
    if user.rhs is None and state_derivatives == "eliminated":
        raise ConfigError(
            "`state_derivatives`='eliminated' needs Explicit dynamics: an implicit residual "
            "r(x, ẋ, …) = 0 is transcribed with ẋ lifted (use 'auto' or 'lifted')"
        )
    n_pts, nx, nu, npar = mesh.n_points, problem.n_x, problem.n_u, problem.n_p
    lifted = (
        user.rhs is None
        or state_derivatives == "lifted"
        or (state_derivatives == "auto" and user.nonlinear_in_states)
    )
    layout = Layout(nx, nu, npar, mesh.n_nodes, n_pts, lifted)
    s_pts = mesh.nodes[:-1]
    frac = np.asarray(mesh.fractions)[mesh.point_interval]
    omega = mesh.quadrature_weights

    # -- scales from the bounds and the guess ------------------------------------------------
    g = guess
    span_g = g["tf"] - g["t0"]
    ts = max(abs(g["t0"]), abs(g["tf"]), span_g)

    def var_scales(variables, values):
        return np.array(
            [v.scale or _auto_scale(v.lower, v.upper, values[i]) for i, v in enumerate(variables)]
        )

    sx = var_scales(problem.states, g["x"])
    su = var_scales(problem.controls, g["u"])
    sp = var_scales(problem.parameters, g["p"][:, None])
    sv = sx / span_g
    v_guess = _guess_derivative(mesh, g["x"], span_g)
    t_guess = g["t0"] + span_g * s_pts
    p_rep = np.repeat(g["p"][:, None], n_pts, axis=1)
    pt_args = (g["x"][:, :-1], v_guess, g["u"], t_guess[None, :], p_rep)
    _, path0, lag0 = (np.asarray(a) for a in user.point.map(n_pts)(*pt_args))
    if problem.dynamics_scale is not None:
        sdyn = np.asarray(problem.dynamics_scale, dtype=float)
    else:
        jac0 = np.abs(np.asarray(user.dyn_jacobian.map(n_pts)(*pt_args)))
        sdyn = np.max(jac0.reshape(nx, n_pts, nx) * sv[None, None, :], axis=(1, 2))
        sdyn = np.where(sdyn > TINY_SCALE, sdyn, 1.0)
    spath = _constraint_scales(problem.path_constraints, user.path_rows, path0)
    sbound = _constraint_scales(problem.boundary_constraints, user.boundary_rows, None)
    if objective_scale is None:
        _, mayer0 = user.boundary(g["x"][:, 0], g["x"][:, -1], g["t0"], g["tf"], g["p"])
        j0 = float(mayer0) + span_g * float(np.asarray(lag0).ravel() @ omega)
        objective_scale = abs(j0) if np.isfinite(j0) and abs(j0) > TINY_SCALE else 1.0
    elif not (np.isfinite(objective_scale) and objective_scale > 0):
        raise ConfigError(f"`objective_scale` must be finite and > 0, got {objective_scale!r}")
    sj = float(objective_scale)
    scales = Scales(ts, sx, sv, su, sp, sdyn, spath, sbound, sj)

    # -- the scaled per-point and boundary functions -----------------------------------------
    zx, zv, zu = ca.SX.sym("xs", nx), ca.SX.sym("vs", nx), ca.SX.sym("us", nu)
    zt0, ztf, zp = ca.SX.sym("t0s"), ca.SX.sym("tfs"), ca.SX.sym("ps", npar)
    kst = ca.SX.sym("k", 3)  # per-point constants: s, ω, φ/2
    # the scales as a symbolic input c = [ts, 1/sj, sx, 1/sx, sv, su, sp, 1/sdyn, 1/spath]
    c_parts = [[ts], [1.0 / sj], sx, 1.0 / sx, sv, su, sp, 1.0 / sdyn if lifted else [], 1 / spath]
    c_val = np.concatenate([np.asarray(a, dtype=float).ravel() for a in c_parts])
    c_sym = ca.SX.sym("c", c_val.size)
    c_split, at = [], 0
    for a in c_parts:
        c_split.append(c_sym[at : at + np.size(a)])
        at += np.size(a)
    c_ts, c_isj, c_sx, c_isx, c_sv, c_su, c_sp, c_idyn, c_ipath = c_split
    x, v, u, p = c_sx * zx, c_sv * zv, (c_su * zu if nu else zu), (c_sp * zp if npar else zp)
    t0, tf = c_ts * zt0, c_ts * ztf
    t = t0 + (tf - t0) * kst[0]
    dyn, path, lag = user.point(x, v, u, t, p)
    if lifted:
        z = ca.vertcat(zx, zv, zu, zt0, ztf, zp)
        rows = [-(tf - t0) * kst[2] * (c_isx * v), c_idyn * dyn]
    else:  # the Radau defect with f at the point (path and lag do not depend on v)
        z = ca.vertcat(zx, zu, zt0, ztf, zp)
        rows = [-(tf - t0) * kst[2] * (c_isx * user.rhs(x, u, t, p))]
    phi = ca.vertcat(*rows, c_ipath * path if spath.size else path)
    obj = (tf - t0) * kst[1] * lag * c_isj
    phi_fun = ca.Function("phi", [z, kst, c_sym], [phi, obj])
    n_phi = phi.numel()
    zb = ca.vertcat(ca.SX.sym("x0s", nx), ca.SX.sym("xfs", nx), zt0, ztf, zp)
    t0, tf = ts * zt0, ts * ztf
    p = _scaled(sp, zp)
    b, mayer = user.boundary(_scaled(sx, zb[:nx]), _scaled(sx, zb[nx : 2 * nx]), t0, tf, p)
    bnd = ca.vertcat(_scaled(1.0 / sbound, b), mayer / sj)
    bnd_fun = ca.Function("bnd", [zb], [bnd])

    # where each per-point / boundary input sits in w
    xi, vi, ui = layout.index("x"), layout.index("v"), layout.index("u")
    pidx = np.arange(layout.p.start, layout.p.stop)
    zidx = np.vstack(
        [
            xi[:, :n_pts],
            *([vi] if lifted else []),
            ui,
            np.zeros((1, n_pts), int),
            np.ones((1, n_pts), int),
            np.repeat(pidx[:, None], n_pts, axis=1),
        ]
    )  # (n_z, n_points)
    bidx = np.concatenate([xi[:, 0], xi[:, -1], [0, 1], pidx])
    kconst = ca.DM(np.vstack([s_pts, omega, frac / 2, np.repeat(c_val[:, None], n_pts, axis=1)]))
    kst_c = ca.vertcat(kst, c_sym)  # the per-point functions take (z, [k; c])
    phi_fun = ca.Function("phi", [z, kst_c], phi_fun(z, kst, c_sym))

    # -- the NLP (MX around the mapped per-point function) -----------------------------------
    w = ca.MX.sym("w", layout.size)
    Z = gather(w, zidx)
    dmat = _radau_matrix(mesh)
    # constraints and objective as separate maps: evaluating f (or its gradient) must not
    # evaluate every constraint row (or the whole Jacobian)
    rows_fun = ca.Function("rows", [z, kst_c], [phi])
    Obj = mapped(ca.Function("obj", [z, kst_c], [obj]), n_pts, threads)(Z, kconst)
    Xs = ca.reshape(w[layout.x], nx, mesh.n_nodes)
    collocation = Xs @ ca.sparsify(ca.DM(dmat.T))
    bvals = bnd_fun(w[bidx.tolist()])
    nb = sum(user.boundary_rows)
    controls = control_rows([c.degree for c in problem.controls], mesh, layout)
    tie = (ca.mtimes(ca.DM.triplet(controls.rows.tolist(), controls.cols.tolist(),
                                   ca.DM(controls.values), controls.count, layout.size), w)
           if controls.count else None)

    def constraints(rows: ca.Function) -> ca.MX:
        """g with the per-point rows evaluated by ``rows`` (SX or its compiled copy)."""
        Phi = mapped(rows, n_pts, threads)(Z, kconst)
        Phi = ca.vertcat(Phi[:nx, :] + collocation, Phi[nx:, :])
        parts = [ca.vec(Phi), *([bvals[list(range(nb))]] if nb else []),
                 *([tie] if tie is not None else [])]
        return ca.vertcat(*parts)

    nlp = {"x": w, "f": ca.sum2(Obj) + bvals[nb], "g": constraints(rows_fun)}
    if derivatives == "casadi":
        options, g_evaluated = {"expand": bool(expand)}, nlp["g"]
    else:
        per_point = per_point_derivatives(phi_fun, n_pts, compile_derivatives)
        options = structured_derivatives(
            layout, per_point, bnd_fun, zidx, bidx, kconst, dmat, n_phi, nb, nlp, threads,
            controls,
        )
        g_evaluated = nlp["g"] if per_point.rows is None else constraints(per_point.rows)
    return Transcription(
        problem.structure(),
        mesh,
        nlp,
        options,
        layout,
        scales,
        user.point,
        user.path_rows,
        user.boundary_rows,
        controls,
        g_evaluated,
    )


def _scaled(scale: np.ndarray, expr):
    """scale ⊙ expr, tolerating empty vectors."""
    return ca.DM(scale) * expr if np.size(scale) else expr
