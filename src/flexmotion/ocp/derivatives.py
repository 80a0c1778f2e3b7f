"""The NLP's derivatives from per-point ones: structured Jacobian and Hessian assembly.

Every nonlinear term of the LGR transcription (:mod:`flexmotion.ocp.transcription`) depends on
one collocation point's variables (plus t0, tf, p). So the Jacobian of the constraints and the
Hessian of the Lagrangian are built symbolically *per point* — small SX Functions of the point's
variables, constants and multipliers (:func:`per_point_derivatives`) — mapped over the points
with ``Function.map``, and scattered into the NLP's sparse Jacobian and upper-triangular
Hessian by constant sparse matrices (:func:`structured_derivatives`); IPOPT receives them as
``jac_g``, ``grad_f`` and ``hess_lag``. The per-point Jacobian and Hessian can run as compiled
C (:mod:`flexmotion.ocp.compiled`, ``compile_derivatives``).

Split from :mod:`flexmotion.ocp.transcription`, which builds the NLP these derivatives are of.
"""

from __future__ import annotations

import shutil
from collections import OrderedDict
from typing import NamedTuple

import casadi as ca
import numpy as np

from flexmotion.ocp.library import Library

__all__ = [
    "COMPILE_DERIVATIVES",
    "JIT_FLAGS",
    "JIT_MIN_WORK",
    "PerPoint",
    "UPGRADE_FLAGS",
    "gather",
    "mapped",
    "per_point_derivatives",
    "structured_derivatives",
]

# Options of the per-point derivative Functions. ("cse": True removes 13 % of the Hessian's
# instructions on the benchmark mechanism but costs 0.57 s CPU of build for no measurable
# gain in solve time, so it is off.)
PER_POINT_OPTIONS: dict = {}
# The per-point Jacobian and Hessian are compiled to C when a compiler is found: on the paper's
# robot (13 200 SX instructions per point Hessian) the mapped Hessian over 500 points takes
# 7.2 ms compiled at -O0 (0.45 s to compile), 3.7 ms at -O1 (1.8 s), 36 ms in CasADi's virtual
# machine. The scales are an input of the per-point functions, so every mesh and move of one
# problem structure shares one compiled copy (_COMPILED, keyed on the per-point function).
# Only NLPs whose Hessian is worth it are compiled (points × Hessian instructions above
# JIT_MIN_WORK, ~5 ms per evaluation in the virtual machine): the paper's 6 × 10 mesh (0.8 M)
# solves in 0.5 s, less than the compiler takes. The library is cached on disk (one compile
# per machine) and can be compiled in the background while a smaller mesh solves
# (flexmotion.ocp.compiled, ``compile_derivatives``).
COMPILE_DERIVATIVES = ("auto", "prefetch", "never")
JIT_FLAGS = ("-O0",)
#: The optimised tier (:class:`flexmotion.ocp.library.Library`), compiled in the background by
#: the first process that finds the -O0 library cached: on the paper's robot -Og takes 3.05 s
#: of gcc for jac/hess/rows (-O0 1.03 s, -O1 3.36 s) and evaluates them over 467 points in
#: 4.2/6.6 ms against -O0's 7.3/13.7 (-O1 4.3/7.1). None: one tier.
UPGRADE_FLAGS: tuple[str, ...] | None = ("-Og",)
JIT_MIN_WORK = 1_000_000
COMPILER = shutil.which("gcc") or shutil.which("cc")
COMPILED_CACHE_SIZE = 16
_COMPILED: OrderedDict = OrderedDict()


def gather(w: ca.MX, idx: np.ndarray) -> ca.MX:
    """Matrix of w entries, shape idx.shape (column-major gather)."""
    flat = idx.T.ravel().tolist()
    return ca.reshape(w[flat], idx.shape[0], idx.shape[1])


class _Scatter(NamedTuple):
    """Where one source's nonzeros go among the global entries (:func:`_scatter`)."""

    #: Per global entry, the source nonzero it takes; the source's size where none (a zero
    #: appended to the source).
    first: list
    #: The further source nonzeros of entries that sum several (the final time's Hessian
    #: entries, summed over the points): entries × source, or None.
    extra: ca.DM | None


def _scatter(n_rows: int, n_cols: int, rows, cols, sources: list[tuple]):
    """Union sparsity of entries (rows, cols) and how each source fills it.

    ``sources`` is a list of (entry_slice, n_source_nonzeros, source_positions) where each
    global entry in ``entry_slice`` receives the source nonzero at ``source_positions``.
    Returns the CasADi Sparsity and, per source, a :class:`_Scatter` (:func:`_apply`): a
    gather of the source's nonzeros, and a sparse product only for the entries that sum
    several (building the whole scatter as a sparse matrix cost ~50 ms per build at 467
    points, in CasADi's list conversions and its product's sparsity).
    """
    rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
    keys = cols * n_rows + rows  # column-major order
    unique, inverse = np.unique(keys, return_inverse=True)
    colind = np.searchsorted(unique // n_rows, np.arange(n_cols + 1), side="left")
    sparsity = ca.Sparsity(n_rows, n_cols, colind.tolist(), (unique % n_rows).tolist())
    scatters = []
    for entries, n_src, positions in sources:
        entry = inverse[entries]
        positions = np.asarray(positions, dtype=np.int64)
        first = np.full(unique.size, n_src, dtype=np.int64)
        taken, at = np.unique(entry, return_index=True)
        first[taken] = positions[at]
        rest = np.ones(entry.size, dtype=bool)
        rest[at] = False
        extra = None
        if rest.any():
            extra = ca.DM(ca.Sparsity.triplet(int(unique.size), int(n_src), entry[rest].tolist(),
                                              positions[rest].tolist()), 1.0)
        scatters.append(_Scatter(first.tolist(), extra))
    return sparsity, scatters


def _apply(scatter: _Scatter, nz: ca.MX) -> ca.MX:
    """The global nonzeros a source's nonzeros ``nz`` (a column) fill (:func:`_scatter`)."""
    taken = ca.vec(ca.vertcat(nz, ca.MX.zeros(1, 1))[scatter.first])
    return taken if scatter.extra is None else taken + ca.mtimes(scatter.extra, nz)


def _nz(m: ca.MX) -> ca.MX:
    """The structural nonzeros of m as a column (column-major order)."""
    return ca.vec(m.nz[:])


def _triplets(sparsity: ca.Sparsity) -> tuple[np.ndarray, np.ndarray]:
    r, c = sparsity.get_triplet()
    return np.asarray(r, dtype=np.int64), np.asarray(c, dtype=np.int64)


def mapped(fun: ca.Function, n: int, threads: int) -> ca.Function:
    """fun mapped over n points, serially or on ``threads`` threads."""
    return fun.map(n, "thread", threads) if threads > 1 else fun.map(n)


class PerPoint(NamedTuple):
    """The per-point Functions the structured derivatives map over the points."""

    jac: ca.Function
    grad: ca.Function
    hess: ca.Function
    #: The compiled copy of the constraint rows Φ (the same numbers as the SX function in
    #: half the time), or None when the derivatives run in the virtual machine.
    rows: ca.Function | None


def per_point_derivatives(phi_fun: ca.Function, n_points: int, mode: str = "auto") -> PerPoint:
    """Per-point Jacobian of (Φ, objective), objective gradient and Lagrangian Hessian.

    Functions of (z, [k; c]) (and, for the Hessian, the point's multipliers and the objective
    weight), cached on ``phi_fun``: the scales are inputs, so all meshes and moves of one
    problem structure share them. The Jacobian, the Hessian and the rows Φ themselves run
    compiled (one library, built once per machine, :mod:`flexmotion.ocp.compiled`) when a C
    compiler is available and ``n_points`` × Hessian instructions exceeds ``JIT_MIN_WORK``,
    or when a smaller mesh finds the library cached or compiled already; ``mode`` is
    ``compile_derivatives`` of :func:`transcribe`.
    """
    key = phi_fun.serialize()
    entry = _COMPILED.get(key)
    if entry is None:
        z, kst = phi_fun.sx_in(0), phi_fun.sx_in(1)
        phi, obj = phi_fun(z, kst)
        lam_pt, lam_f = ca.SX.sym("lam", phi.numel()), ca.SX.sym("lam_f")
        jac = ca.jacobian(ca.vertcat(phi, obj), z)
        hess = ca.hessian(ca.dot(lam_pt, phi) + lam_f * obj, z)[0]
        entry = {
            "grad": ca.Function("grad_pt", [z, kst], [ca.jacobian(obj, z)], PER_POINT_OPTIONS),
            "jac": ca.Function("jac_pt", [z, kst], [jac], PER_POINT_OPTIONS),
            "hess": ca.Function("hess_pt", [z, kst, lam_pt, lam_f], [hess], PER_POINT_OPTIONS),
            "rows": ca.Function("rows_pt", [z, kst], [phi], PER_POINT_OPTIONS),
        }
        entry["library"] = Library((entry["jac"], entry["hess"], entry["rows"]))
        _COMPILED[key] = entry
        while len(_COMPILED) > COMPILED_CACHE_SIZE:
            _COMPILED.popitem(last=False)
    _COMPILED.move_to_end(key)
    library = None
    if mode != "never":
        worth = n_points * entry["hess"].n_instructions() > JIT_MIN_WORK
        library = entry["library"].functions(
            worth=worth, prefetch=mode == "prefetch", compiler=COMPILER, flags=JIT_FLAGS,
            upgrade=UPGRADE_FLAGS,
        )
    if library:
        jac_pt, hess_pt, rows_pt = library
        return PerPoint(jac_pt, entry["grad"], hess_pt, rows_pt)
    return PerPoint(entry["jac"], entry["grad"], entry["hess"], None)


def structured_derivatives(
    layout, per_point: PerPoint, bnd_fun, zidx, bidx, kconst, dmat, n_phi, nb, nlp, threads,
    controls,
):
    """Custom grad_f, jac_g and hess_lag from per-point derivative Functions.

    ``controls`` (a :class:`~flexmotion.ocp.control_degree.ControlRows`) are constant linear
    rows after the boundary rows: Jacobian entries like D's, nothing in the Hessian.
    """
    n_pts, n_w = layout.n_points, layout.size
    n_g = n_phi * n_pts + nb + controls.count
    nx = layout.n_x
    jac_pt, grad_pt, hess_pt = per_point.jac, per_point.grad, per_point.hess
    lam_f = ca.SX.sym("lam_f")
    zb = bnd_fun.sx_in(0)
    bnd = bnd_fun(zb)
    jac_b = ca.Function("jac_b", [zb], [ca.jacobian(bnd, zb)])
    lam_b = ca.SX.sym("lam_b", nb)
    weights_b = ca.vertcat(lam_b, lam_f)
    hess_b = ca.Function("hess_b", [zb, lam_b, lam_f], [ca.hessian(ca.dot(weights_b, bnd), zb)[0]])

    # Jacobian entries: per point (rows of Φ, objective row → gradient), D, boundary
    jr, jc = _triplets(jac_pt.sparsity_out(0))
    nnz_pt = jr.size
    pt_of = np.repeat(np.arange(n_pts), nnz_pt)
    src_r, src_c = np.tile(jr, n_pts), np.tile(jc, n_pts)
    glob_c = zidx[src_c, pt_of]
    is_obj = src_r == n_phi
    # the objective row's nonzeros are grad_pt's, in the same (column) order, point by point
    nnz_g = int(np.count_nonzero(jr == n_phi))
    grad_src = np.arange(nnz_g * n_pts)
    src_pos = np.arange(nnz_pt * n_pts)
    dr, dc = np.nonzero(dmat)  # collocation rows: Xs·Dᵀ adds D[i, m] at (row j of point i, X_jm)
    d_rows = (dr[:, None] * n_phi + np.arange(nx)[None, :]).ravel()
    d_cols = layout.index("x")[:, dc].T.ravel()
    d_vals = np.repeat(dmat[dr, dc], nx)
    br, bc = _triplets(jac_b.sparsity_out(0))
    b_is_obj = br == nb
    b_pos = np.arange(br.size)

    pt_rows = pt_of[~is_obj] * n_phi + src_r[~is_obj]
    # the constant entries: D's and the control-degree rows'
    d_rows = np.concatenate([d_rows, n_phi * n_pts + nb + controls.rows])
    d_cols = np.concatenate([d_cols, controls.cols])
    d_vals = np.concatenate([d_vals, controls.values])
    rows = np.concatenate([pt_rows, d_rows, n_phi * n_pts + br[~b_is_obj]])
    cols = np.concatenate([glob_c[~is_obj], d_cols, bidx[bc[~b_is_obj]]])
    n1, n2 = pt_rows.size, d_rows.size
    jac_sp, (p_pt, p_d, p_b) = _scatter(
        n_g,
        n_w,
        rows,
        cols,
        [
            (slice(0, n1), nnz_pt * n_pts, src_pos[~is_obj]),
            (slice(n1, n1 + n2), n2, np.arange(n2)),
            (slice(n1 + n2, None), br.size, b_pos[~b_is_obj]),
        ],
    )
    d_nz = ca.evalf(_apply(p_d, ca.MX(ca.DM(d_vals))))  # constant: once, at the build
    grad_sp, (q_pt, q_b) = _scatter(
        n_w,
        1,
        np.concatenate([glob_c[is_obj], bidx[bc[b_is_obj]]]),
        np.zeros(int(is_obj.sum() + b_is_obj.sum()), int),
        [
            (slice(0, int(is_obj.sum())), nnz_g * n_pts, grad_src),
            (slice(int(is_obj.sum()), None), br.size, b_pos[b_is_obj]),
        ],
    )

    # Hessian entries (upper triangle in w): per point and boundary
    hr, hc = _triplets(hess_pt.sparsity_out(0))
    nnz_h = hr.size
    h_of = np.repeat(np.arange(n_pts), nnz_h)
    gr, gc = zidx[np.tile(hr, n_pts), h_of], zidx[np.tile(hc, n_pts), h_of]
    keep = gr <= gc
    hbr, hbc = _triplets(hess_b.sparsity_out(0))
    gbr, gbc = bidx[hbr], bidx[hbc]
    keep_b = gbr <= gbc
    n_h1 = int(keep.sum())
    hess_sp, (r_pt, r_b) = _scatter(
        n_w,
        n_w,
        np.concatenate([gr[keep], gbr[keep_b]]),
        np.concatenate([gc[keep], gbc[keep_b]]),
        [
            (slice(0, n_h1), nnz_h * n_pts, np.arange(nnz_h * n_pts)[keep]),
            (slice(n_h1, None), hbr.size, np.arange(hbr.size)[keep_b]),
        ],
    )

    # the three Functions, in MX around the mapped per-point derivatives
    w, par = nlp["x"], ca.MX.sym("p", 0, 1)
    Z = gather(w, zidx)
    wb = w[bidx.tolist()]
    jm = mapped(jac_pt, n_pts, threads)(Z, kconst)
    jb = jac_b(wb)
    jac_nz = _apply(p_pt, _nz(jm)) + d_nz + (_apply(p_b, _nz(jb)) if br.size else 0)
    gm = mapped(grad_pt, n_pts, threads)(Z, kconst)
    grad_nz = _apply(q_pt, _nz(gm)) + (_apply(q_b, _nz(jb)) if br.size else 0)
    lam_f_mx, lam_g_mx = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
    lam_pts = ca.reshape(lam_g_mx[: n_phi * n_pts], n_phi, n_pts)
    hm = mapped(hess_pt, n_pts, threads)(Z, kconst, lam_pts, ca.repmat(lam_f_mx, 1, n_pts))
    hb = hess_b(wb, lam_g_mx[n_phi * n_pts : n_phi * n_pts + nb], lam_f_mx)
    hess_nz = _apply(r_pt, _nz(hm)) + (_apply(r_b, _nz(hb)) if hbr.size else 0)
    # CasADi's signatures of grad_f and jac_g carry f and g beside the derivative, but its
    # IPOPT interface takes f and g from nlp_f and nlp_g only (the same iterates to the last
    # digit with garbage in these outputs, measured on the paper's case): zeros of their
    # shape spare an evaluation of every row per Jacobian (3.9 ms at 467 points).
    n_f_rows = nlp["f"].numel()
    return {
        "grad_f": ca.Function("grad_f", [w, par], [ca.MX.zeros(n_f_rows, 1),
                                                   ca.densify(ca.MX(grad_sp, grad_nz))]),
        "jac_g": ca.Function("jac_g", [w, par], [ca.MX.zeros(n_g, 1), ca.MX(jac_sp, jac_nz)]),
        "hess_lag": ca.Function(
            "hess_lag", [w, par, lam_f_mx, lam_g_mx], [ca.MX(hess_sp, hess_nz)]
        ),
    }
