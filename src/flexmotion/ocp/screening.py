"""Path-row screening: inequality rows far from their bounds left out of the NLP.

Most path inequalities of a trajectory problem hold with room to spare on most of the
horizon (on the robot planner's refined meshes ~96 % of them are more than 10 % of their
bound away from it). IPOPT still carries each of them, with its slack, in every KKT
system it factorises. A Solver built from a solution on another mesh (mesh refinement)
knows where the rows will be nearly active, so it can solve the NLP with only those rows
and check the others afterwards — the idea of constraint reduction in interior-point
methods (Tits, Absil & Woessner, SIAM J. Optim. 17, 2006: only the constraints near
activity enter the Newton system), here applied between NLP solves instead of within one.

:class:`RowScreen` holds which rows of the NLP's constraint vector g the solver sees:

- every equality row (collocation defects, equality path rows, boundary rows), always;
- an inequality path row at a point where, at the starting point, its slack to the nearer
  bound is below ``margin`` in the NLP's scaled units (rows are divided by their largest
  finite bound, so 0.1 means "within 10 % of the bound"), and the same row at the
  ``NEIGHBOURS`` points on either side.

After a solve, :func:`solve_screened` evaluates every dropped row at the solution. A point
that satisfies them all (to the solver's tolerance) is a KKT point of the full NLP too,
with zero multipliers for the dropped rows; otherwise the violated rows (and their
neighbours) are added and the NLP is solved again from the same start. The solution's
multipliers always come back in the full NLP's layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexmotion.errors import ConfigError

__all__ = ["NEIGHBOURS", "RowScreen", "check_margin", "solve_screened"]

#: Points on either side of a nearly active point whose row is kept too: the previous mesh's
#: solution locates a bound's contact only to within its own interval.
NEIGHBOURS = 1
#: Re-solves with widened rows before the full NLP is solved (a safeguard: one widening adds
#: every violated row at once, so one is usually enough).
MAX_WIDENINGS = 2


def check_margin(margin) -> None:
    """Raise ConfigError unless ``margin`` is None or a finite number > 0."""
    if margin is None:
        return
    if isinstance(margin, bool) or not isinstance(margin, int | float) or not (
            math.isfinite(margin) and margin > 0):
        raise ConfigError(
            f"`path_screening` must be None (every row) or a margin > 0 in scaled units "
            f"(0.1 = within 10 % of a bound), got {margin!r}")


@dataclass(frozen=True, eq=False)
class RowScreen:
    """Which rows of an NLP's g the solver sees.

    Attributes
    ----------
    keep : ndarray of bool, (n_g,)
        True for the rows in the screened NLP.
    candidates : ndarray of bool, (n_g,)
        The rows that may be dropped (inequality rows of the per-point path block).
    n_phi, n_points : int
        Rows per collocation point and points: g starts with the per-point block,
        point-major (row r of point i at ``i * n_phi + r``).
    """

    keep: np.ndarray
    candidates: np.ndarray
    n_phi: int
    n_points: int

    @classmethod
    def at_point(cls, transcription, values: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
                 margin: float) -> RowScreen:
        """The screen of the rows ``values`` (scaled g at a starting point) puts near a bound.

        Parameters
        ----------
        transcription : Transcription
        values, lbg, ubg : ndarray, (n_g,)
            Scaled constraint values and bounds (:meth:`Transcription.bounds`).
        margin : float
            Slack (scaled units) below which a row is kept.
        """
        n_phi, n_points = transcription.n_phi, transcription.layout.n_points
        first_path = transcription.layout.n_x + transcription.n_dynamics_rows
        candidates = np.zeros(lbg.size, dtype=bool)
        candidates[: n_phi * n_points].reshape(n_points, n_phi)[:, first_path:] = True
        candidates &= lbg != ubg
        slack = np.minimum(values - lbg, ubg - values)
        screen = cls(~candidates, candidates, n_phi, n_points)
        return screen.widened(~(slack > margin))

    @property
    def n_kept(self) -> int:
        """Rows the solver sees."""
        return int(np.count_nonzero(self.keep))

    @property
    def index(self) -> list[int]:
        """The kept rows' positions in g."""
        return np.flatnonzero(self.keep).tolist()

    def widened(self, rows: np.ndarray) -> RowScreen:
        """This screen with the candidate ``rows`` (bool over g) and their neighbours kept."""
        rows = rows & self.candidates
        grown = rows.copy()
        block, grown_block = self._block(rows), self._block(grown)
        for shift in range(1, NEIGHBOURS + 1):
            grown_block[shift:] |= block[:-shift]
            grown_block[:-shift] |= block[shift:]
        return RowScreen(self.keep | (grown & self.candidates), self.candidates, self.n_phi,
                         self.n_points)

    def everything(self) -> RowScreen:
        """The screen that keeps every row (the full NLP)."""
        return self.widened(self.candidates)

    def _block(self, rows: np.ndarray) -> np.ndarray:
        """The per-point block of a g-sized array as a (n_points, n_phi) view."""
        return rows[: self.n_phi * self.n_points].reshape(self.n_points, self.n_phi)

    def reduce(self, values) -> np.ndarray:
        """The kept entries of a g-sized vector."""
        return np.asarray(values, dtype=float).ravel()[self.keep]

    def expand(self, values) -> np.ndarray:
        """A kept-size vector back in g's layout, zero in the dropped rows."""
        full = np.zeros(self.keep.size)
        full[self.keep] = np.asarray(values, dtype=float).ravel()
        return full

    def nlp(self, transcription) -> tuple[dict, dict]:
        """The screened NLP and its derivative options (``jac_g``, ``hess_lag``).

        The per-point functions still evaluate every row (cheap beside the KKT systems);
        the Jacobian keeps the kept rows, and the Hessian of the Lagrangian takes the kept
        rows' multipliers, scattered into g's layout with zeros for the dropped ones.
        """
        nlp, options = transcription.nlp, dict(transcription.options)
        index = self.index
        screened = {"x": nlp["x"], "f": nlp["f"], "g": transcription.g_evaluated[index]}
        if "jac_g" not in options:  # CasADi differentiates the screened NLP itself
            return screened, options
        w, par = nlp["x"], ca.MX.sym("p", 0, 1)
        values, jacobian = options["jac_g"](w, par)
        scatter = ca.DM(ca.Sparsity.triplet(self.keep.size, len(index), index,
                                            list(range(len(index)))), 1.0)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(index))
        hessian = options["hess_lag"](w, par, lam_f, ca.mtimes(scatter, lam_g))
        options["jac_g"] = ca.Function("jac_g", [w, par], [values[index], jacobian[index, :]])
        options["hess_lag"] = ca.Function("hess_lag", [w, par, lam_f, lam_g], [hessian])
        return screened, options


def solve_screened(solver, kind, bounds: dict, start: dict, *, constraints: ca.Function,
                   tolerance: float):
    """Solve ``solver``'s screened NLP; widen the screen and re-solve while a dropped row fails.

    Parameters
    ----------
    solver : Solver
        With a screen (``solver.screen``); :meth:`Solver.rescreen` widens it.
    kind : None or str
        Which of the Solver's nlpsols (:meth:`Solver.nlpsol_for`).
    bounds : dict
        ``lbx``, ``ubx``, ``lbg``, ``ubg`` of the full NLP (scaled).
    start : dict
        ``x0`` and optionally ``lam_x0``, ``lam_g0`` (full layout).
    constraints : Function
        w -> g of the full NLP.
    tolerance : float
        Violation (scaled) a dropped row may show at the solution.

    Returns
    -------
    result : dict
        nlpsol's outputs with ``g`` and ``lam_g`` in the full layout.
    stats : dict
        The last solve's statistics, ``iter_count`` summed over the re-solves and
        ``screened_rows`` the rows of the last screened NLP.
    """
    iterations = 0
    lbg, ubg = bounds["lbg"], bounds["ubg"]
    for widening in range(MAX_WIDENINGS + 2):
        screen = solver.screen
        args = {**bounds, "lbg": screen.reduce(lbg), "ubg": screen.reduce(ubg), **start}
        nlpsol = solver.nlpsol_for(kind, args["lbg"], args["ubg"])
        if "lam_g0" in start:
            args["lam_g0"] = screen.reduce(start["lam_g0"])
        result = dict(nlpsol(**args))
        stats = dict(nlpsol.stats())
        iterations += int(stats.get("iter_count", 0))
        values = np.asarray(constraints(result["x"])).ravel()
        result["g"], result["lam_g"] = values, screen.expand(result["lam_g"])
        violated = ~screen.keep & ((values < lbg - tolerance) | (values > ubg + tolerance))
        if not violated.any() or screen.keep.all():
            break
        solver.rescreen(screen.widened(violated) if widening < MAX_WIDENINGS
                        else screen.everything())
    stats["iter_count"], stats["screened_rows"] = iterations, screen.n_kept
    return result, stats
