"""Solve a transcribed problem with IPOPT (exact sparse Hessian) through CasADi.

:class:`Solver` builds the NLP and the ``nlpsol`` once for a problem structure and a mesh;
:meth:`Solver.solve` re-solves problems with new numbers (bounds, boundary values,
path-constraint bounds, time bounds) by passing them as lbx/ubx/lbg/ubg. :func:`solve` is the
one-shot convenience and keeps a small cache of Solvers keyed on the structure.
This is the only module that calls ``casadi.nlpsol`` (Andersson et al., Math. Prog. Comp. 11,
2019; IPOPT: Wächter & Biegler, Math. Programming 106, 2006).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np

from flexmotion.errors import ConfigError, raise_if_interrupted
from flexmotion.ocp.mesh import Mesh
from flexmotion.ocp.options import DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE, SolverOptions
from flexmotion.ocp.problem import Problem
from flexmotion.ocp.screening import RowScreen, solve_screened
from flexmotion.ocp.solution import (
    SUCCESS_STATUSES,
    Solution,
    advice,
    estimate_costates,
    extrapolate_controls,
    node_derivatives,
)
from flexmotion.ocp.transcription import Transcription, _guess_derivative, transcribe
from flexmotion.ocp.transfer import transfer

__all__ = [
    "DEFAULT_MAX_ITERATIONS",
    "DEFAULT_TOLERANCE",
    "Guess",
    "Progress",
    "Solver",
    "SolverOptions",
    "clear_cache",
    "initial_guess",
    "solve",
]

GUESS_BOUND_TOL = 1e-9  # Relative slack when checking a user guess against the bounds.
CACHE_SIZE = 8  # Solvers kept by solve(); each holds one nlpsol.
# IPOPT restarted from a previous primal-dual solution of the same NLP: small bound pushes and
# barrier parameter keep the iterate near it. On the benchmark mechanism, re-solving for two new
# targets took 27 and 30 iterations (33 cold); pushes of 1e-9 / mu_init 1e-5 took 25 and 54, the
# adaptive barrier 54 and 151.
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-6,
    "warm_start_bound_frac": 1e-6,
    "warm_start_slack_bound_push": 1e-6,
    "warm_start_slack_bound_frac": 1e-6,
    "warm_start_mult_bound_push": 1e-6,
    "mu_strategy": "monotone",
    "mu_init": 1e-4,
}
# IPOPT restarted from a solution carried over from another mesh (flexmotion.ocp.transfer):
# the barrier starts near its final value and the point is barely pushed off its bounds, so
# the shared intervals stay at their optimum. On the refined paper case (465 and 467 points,
# 74 % and 99 % of the intervals shared) 11 and 1 iterations instead of 21 and 19 from the
# primal point alone; with the options above (μ = 1e-4) the 467-point mesh took 42 and ended
# 2.6e-6 away in t_f; with pushes and μ of 1e-8, 11 and 7 iterations, but 3.8e-6 away.
MESH_WARM_START_OPTIONS = {
    **WARM_START_OPTIONS,
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-11,
}


@dataclass(frozen=True)
class Guess:
    """An initial guess from arrays or functions of time (anything absent gets a default).

    Parameters
    ----------
    time : array_like, shape (n_t,), optional
        Times of the ``states``/``controls`` samples; default evenly spaced over the guessed
        [t0, tf].
    states : array_like (n_x, n_t) or callable t (n,) -> (n_x, n), optional
    controls : array_like (n_u, n_t) or callable t (n,) -> (n_u, n), optional
    parameters : array_like, shape (n_p,), optional
    initial_time, final_time : float, optional
        Override the guesses of FreeTime.
    """

    time: np.ndarray | None = None
    states: np.ndarray | Callable | None = None
    controls: np.ndarray | Callable | None = None
    parameters: np.ndarray | None = None
    initial_time: float | None = None
    final_time: float | None = None


@dataclass(frozen=True)
class Progress:
    """What an iteration callback receives after each IPOPT iteration.

    Attributes
    ----------
    iteration : int
        IPOPT iteration number (0 is the starting point).
    objective : float
        Unscaled objective at the current iterate.
    constraint_violation : float
        Largest violation of the scaled constraint bounds (IPOPT's primal infeasibility
        measure, before its own scaling).
    """

    iteration: int
    objective: float
    constraint_violation: float


class _IterationCallback(ca.Callback):
    """Adapter from CasADi's iteration_callback to ``callback(Progress) -> bool | None``."""

    def __init__(self, function: Callable, n_w: int, n_g: int, objective_scale: float):
        ca.Callback.__init__(self)
        self._function, self._n_w, self._n_g = function, n_w, n_g
        self._objective_scale = objective_scale
        self.bounds = (np.zeros(n_g), np.zeros(n_g))
        self.iteration = -1  # CasADi calls once for the starting point: that is iteration 0
        self.construct("flexmotion_progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self._n_w)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self._n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.iteration += 1
        g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
        lo, hi = self.bounds
        violation = float(np.max(np.maximum(lo - g, g - hi), initial=0.0))
        objective = float(arg[ca.nlpsol_out().index("f")]) * self._objective_scale
        stop = self._function(Progress(self.iteration, objective, violation))
        return [1 if stop else 0]


def _ipopt_reason(text: str) -> str:
    """The line of a CasADi/IPOPT option error that names the problem."""
    for marker in ("No such IPOPT option", "is not a valid setting", "type mismatch"):
        for line in text.splitlines():
            if marker in line:
                return (
                    line.split(": ", 1)[-1].strip()
                    if marker != "No such IPOPT option"
                    else line[line.index(marker) :].strip()
                )
    if "Invalid options were detected" in text:
        return "an option value is out of range or not a valid choice; IPOPT printed which"
    return " ".join(text.split())[-200:]


def _default_value(var, lo: float, hi: float) -> float:
    """Variable.guess, else 0, clipped into [lo, hi]."""
    return float(np.clip(0.0 if var.guess is None else var.guess, lo, hi))


def _sampled(value, name: str, rows: int, times: np.ndarray, sample_t, t_new) -> np.ndarray:
    if callable(value):
        out = np.asarray(value(t_new), dtype=float)
        if out.shape == (t_new.size,) and rows == 1:
            out = out[None, :]
        if out.shape != (rows, t_new.size):
            raise ConfigError(
                f"`guess.{name}` callable must return shape ({rows}, n) for n times, "
                f"got {out.shape}"
            )
        return out
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 1 and rows == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] != rows:
        raise ConfigError(f"`guess.{name}` must have shape ({rows}, n_t), got {arr.shape}")
    tt = np.linspace(times[0], times[1], arr.shape[1]) if sample_t is None else sample_t
    if tt.shape != (arr.shape[1],) or np.any(np.diff(tt) <= 0):
        raise ConfigError(
            f"`guess.time` must be increasing with {arr.shape[1]} entries (one per column of "
            f"`guess.{name}`), got shape {tt.shape}"
        )
    if arr.shape[1] == 1:
        return np.repeat(arr, t_new.size, axis=1)
    return np.vstack([np.interp(t_new, tt, row) for row in arr])


def _check_inside(values, variables, name: str) -> None:
    for i, v in enumerate(variables):
        tol = GUESS_BOUND_TOL * max(1.0, abs(v.lower) if np.isfinite(v.lower) else 1.0)
        row = values[i]
        if np.any(row < v.lower - tol) or np.any(row > v.upper + tol):
            raise ConfigError(
                f"`guess.{name}` for {v.name!r} leaves its bounds [{v.lower}, {v.upper}]: "
                f"range [{row.min():.6g}, {row.max():.6g}]"
            )


def initial_guess(problem: Problem, mesh: Mesh, guess=None) -> dict:
    """Resolve a guess onto the mesh nodes (unscaled).

    Parameters
    ----------
    problem : Problem
    mesh : Mesh
    guess : None, Guess or Solution
        None: states linear from their initial to their final values (fixed value, middle of
        a finite range, Variable.guess or 0 clipped to the bounds), controls and parameters
        constant. A Solution (any mesh) is interpolated: a warm start.

    Returns
    -------
    dict
        t0, tf (float), p (n_p,), x (n_x, n_nodes), u (n_u, n_points).
    """
    if isinstance(guess, Solution):
        t0, tf = guess.initial_time, guess.final_time
        t_nodes = t0 + (tf - t0) * mesh.nodes
        x = guess(t_nodes)
        u = guess.control(t_nodes[:-1]) if problem.n_u else np.zeros((0, mesh.n_points))
        lo = np.array([[v.lower] for v in problem.states])
        hi = np.array([[v.upper] for v in problem.states])
        x = np.clip(x, lo, hi)
        if problem.n_u:
            ulo = np.array([[v.lower] for v in problem.controls])
            uhi = np.array([[v.upper] for v in problem.controls])
            u = np.clip(u, ulo, uhi)
        t0 = float(np.clip(t0, problem.initial_time.lower, problem.initial_time.upper))
        tf = float(np.clip(tf, problem.final_time.lower, problem.final_time.upper))
        return {"t0": t0, "tf": tf, "p": np.asarray(guess.p, float), "x": x, "u": u}
    if guess is None:
        guess = Guess()
    if not isinstance(guess, Guess):
        raise ConfigError(
            f"`guess` must be None, a Guess or a Solution, got {type(guess).__name__}"
        )
    t0 = problem.initial_time.initial_guess if guess.initial_time is None else guess.initial_time
    tf = problem.final_time.initial_guess if guess.final_time is None else guess.final_time
    t0, tf = float(t0), float(tf)
    if not tf > t0:
        raise ConfigError(
            f"the guessed time span must be positive, got initial_time={t0}, final_time={tf}"
        )
    for name, tv, spec in (
        ("initial_time", t0, problem.initial_time),
        ("final_time", tf, problem.final_time),
    ):
        if not spec.lower <= tv <= spec.upper:
            raise ConfigError(
                f"`guess.{name}` = {tv} lies outside its bounds [{spec.lower}, {spec.upper}]"
            )
    t_nodes = t0 + (tf - t0) * mesh.nodes
    sample_t = None if guess.time is None else np.asarray(guess.time, dtype=float).ravel()
    if guess.states is not None:
        x = _sampled(guess.states, "states", problem.n_x, (t0, tf), sample_t, t_nodes)
        _check_inside(x, problem.states, "states")
    else:
        lo0, hi0 = problem.boundary_bounds("initial")
        lof, hif = problem.boundary_bounds("final")
        a = np.array([_default_value(v, lo0[i], hi0[i]) for i, v in enumerate(problem.states)])
        b = np.array([_default_value(v, lof[i], hif[i]) for i, v in enumerate(problem.states)])
        x = a[:, None] + (b - a)[:, None] * mesh.nodes[None, :]
    if guess.controls is not None:
        u = _sampled(guess.controls, "controls", problem.n_u, (t0, tf), sample_t, t_nodes[:-1])
        _check_inside(u, problem.controls, "controls")
    else:
        u0 = np.array([_default_value(v, v.lower, v.upper) for v in problem.controls])
        u = np.repeat(u0.reshape(-1, 1), mesh.n_points, axis=1)
    if guess.parameters is not None:
        p = np.asarray(guess.parameters, dtype=float).ravel()
        if p.shape != (problem.n_p,):
            raise ConfigError(f"`guess.parameters` must have shape ({problem.n_p},), got {p.shape}")
        _check_inside(p[:, None], problem.parameters, "parameters")
    else:
        p = np.array([_default_value(v, v.lower, v.upper) for v in problem.parameters])
    return {"t0": t0, "tf": tf, "p": p, "x": x, "u": u.reshape(problem.n_u, mesh.n_points)}


class Solver:
    """An NLP and its IPOPT instance, built once for one problem structure and mesh.

    Parameters
    ----------
    problem : Problem
        Its callables fix the structure; its numbers (and ``guess``) set the scales.
    mesh : Mesh
    guess : None, Guess or Solution
        Used for the scales (and as the default guess of :meth:`solve`).
    options : SolverOptions, optional
        How the NLP is built and solved (default ``SolverOptions()``).
    **overrides
        Fields of :class:`~flexmotion.ocp.SolverOptions` replaced in ``options``
        (``Solver(problem, mesh, tolerance=1e-10)``); an unknown name raises ConfigError.
    """

    def __init__(
        self,
        problem: Problem,
        mesh: Mesh,
        *,
        guess=None,
        options: SolverOptions | None = None,
        **overrides,
    ):
        options = SolverOptions.make(options, **overrides)
        if not isinstance(problem, Problem):
            raise ConfigError(f"`problem` must be a Problem, got {type(problem).__name__}")
        if not isinstance(mesh, Mesh):
            raise ConfigError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
        self.options = options
        ipopt_options = options.ipopt
        verbose = options.verbose
        start = time.perf_counter()
        self.problem = problem
        self.mesh = mesh
        self._guess = guess
        g = initial_guess(problem, mesh, guess)
        self.transcription: Transcription = transcribe(
            problem,
            mesh,
            guess=g,
            derivatives=options.derivatives,
            expand=options.expand,
            threads=options.threads,
            objective_scale=options.objective_scale,
            state_derivatives=options.state_derivatives,
            compile_derivatives=options.compile_derivatives,
        )
        ipopt = {
            "print_level": 5 if verbose else 0,
            "sb": "yes",
            "option_file_name": "",  # never read an ipopt.opt (docs/hardening.md)
            "tol": float(options.tolerance),
            "max_iter": int(options.max_iterations),
            "hessian_approximation": "exact",
            # Adaptive barrier updates: 33 instead of 45 iterations on the 15-state mechanism of
            # benchmarks/ocp_core.py, same optima on the test problems.
            "mu_strategy": "adaptive",
            # MUMPS's AMF ordering, which its automatic choice uses below ~10⁴ KKT rows and
            # leaves for METIS above: on the two-mass-spring at 2000 points METIS makes the
            # factor 13 % larger (410 vs 363 doubles per point; AMF stays linear in the
            # points) and needs 5.5 instead of 4.5 back-solves per iteration
            # (benchmarks/ocp_scaling.py --profile).
            "mumps_pivot_order": 2,
        }
        if options.max_wall_time is not None:
            ipopt["max_wall_time"] = float(options.max_wall_time)
        ipopt.update(ipopt_options)
        # No nlp_grad: CasADi builds it by differentiating f and g for λ_p, which this NLP
        # has none of (no NLP parameters) and the compiled rows (Transcription.g_evaluated)
        # could not give.
        opts = {"ipopt": ipopt, "print_time": bool(verbose), "error_on_fail": False,
                "no_nlp_grad": True}
        opts.update(self.transcription.options)
        self._opts = opts
        self._user_ipopt = ipopt_options
        self._g_function: ca.Function | None = None  # w -> g, built on first use
        self.screen: RowScreen | None = None  # path rows left out (options.path_screening)
        if options.path_screening is not None and isinstance(guess, Solution):
            tr = self.transcription
            _, _, lbg, ubg = tr.bounds(problem)
            values = np.asarray(self._constraints()(_packed(tr, mesh, g))).ravel()
            self.screen = RowScreen.at_point(tr, values, lbg, ubg, options.path_screening)
        try:
            self.rescreen(self.screen)
        except RuntimeError as exc:  # IPOPT rejected an option: say which, in one line
            raise ConfigError(
                f"`ipopt_options` {self._user_ipopt!r}: IPOPT rejected them "
                f"({_ipopt_reason(str(exc))})"
            ) from None
        self.build_time = time.perf_counter() - start
        self._built_reported = False

    def _constraints(self) -> ca.Function:
        """w -> g of the full NLP (scaled), built on first use."""
        if self._g_function is None:
            tr = self.transcription
            self._g_function = ca.Function("g", [tr.nlp["x"]], [tr.g_evaluated])
        return self._g_function

    def _make_nlpsol(self, name: str, opts: dict):
        """IPOPT on the NLP, or on its screened rows (:mod:`flexmotion.ocp.screening`)."""
        tr = self.transcription
        if self.screen is None:
            nlp = {"x": tr.nlp["x"], "f": tr.nlp["f"], "g": tr.g_evaluated}
            return ca.nlpsol(name, "ipopt", nlp, opts)
        nlp, derivatives = self.screen.nlp(tr)
        return ca.nlpsol(name, "ipopt", nlp, {**opts, **derivatives})

    def rescreen(self, screen: RowScreen | None) -> None:
        """Solve with these path rows from now on (rebuilds the nlpsols, ~ms)."""
        self.screen = screen
        if self.options.callback is not None:
            tr = self.transcription
            n_g = tr.nlp["g"].numel() if screen is None else screen.n_kept
            self._callback = _IterationCallback(
                self.options.callback, tr.layout.size, n_g, tr.scales.objective
            )
            self._opts["iteration_callback"] = self._callback
        else:
            self._callback = None
        self._nlpsol = self._make_nlpsol("flexmotion_ocp", self._opts)
        self._warm_nlpsols: dict = {}

    def nlpsol_for(self, kind: str | None, lbg: np.ndarray, ubg: np.ndarray):
        """The nlpsol of a solve (None the cold one, "same" or "mesh" a warm one), its
        progress callback reset to the constraint bounds ``lbg``, ``ubg`` it is given."""
        if self._callback is not None:
            self._callback.bounds, self._callback.iteration = (lbg, ubg), -1
        return self._nlpsol if kind is None else self._warm_solver(kind)

    def _warm_solver(self, kind: str = "same"):
        """The same NLP with IPOPT's warm-start options (built on first use, ~ms).

        ``kind`` "same": a restart from this NLP's own solution (``WARM_START_OPTIONS``);
        "mesh": from one carried over from another mesh (``MESH_WARM_START_OPTIONS``).
        """
        if kind not in self._warm_nlpsols:
            opts = dict(self._opts)
            ipopt = dict(opts["ipopt"])
            ipopt.update(WARM_START_OPTIONS if kind == "same" else MESH_WARM_START_OPTIONS)
            ipopt.update(self._user_ipopt)
            opts["ipopt"] = ipopt
            self._warm_nlpsols[kind] = self._make_nlpsol(f"flexmotion_ocp_warm_{kind}", opts)
        return self._warm_nlpsols[kind]

    def solve(
        self, problem: Problem | None = None, *, guess=None, multipliers: bool = False
    ) -> Solution:
        """Solve ``problem`` (default: the one built for) without rebuilding.

        Parameters
        ----------
        problem : Problem, optional
            Same structure as the built one (same callables, names, sizes); any numbers.
        guess : None, Guess or Solution
            Default: the Solver's guess when ``problem`` is omitted, else the problem's
            default guess.
        multipliers : bool
            With ``guess`` a Solution on another mesh: start IPOPT from its primal-dual point
            carried over by :func:`flexmotion.ocp.transfer.transfer` (the intervals both
            meshes share unchanged, the others interpolated) at a small barrier parameter,
            instead of from the interpolated primal point alone. Pays when most intervals are
            shared (a late refinement step); ignored for other guesses.

        Returns
        -------
        Solution
            Check ``solution.success`` or call ``solution.raise_for_status()``.
        """
        if problem is None:
            problem = self.problem
            guess = self._guess if guess is None else guess
        if not isinstance(problem, Problem):
            raise ConfigError(f"`problem` must be a Problem, got {type(problem).__name__}")
        if problem.structure() != self.transcription.problem_structure:
            raise ConfigError(
                "`problem` has a different structure from the one this Solver was built for "
                "(names, sizes, dynamics/constraint/objective callables must be the same "
                "objects); build a new Solver for it"
            )
        tr = self.transcription
        lbx, ubx, lbg, ubg = tr.bounds(problem)
        warm = guess.warm_start if isinstance(guess, Solution) else None
        if warm is not None and warm[0] is tr:
            # A solution of this very NLP: restart IPOPT from its primal-dual point.
            kind, args = "same", {"x0": warm[1], "lam_x0": warm[2], "lam_g0": warm[3]}
        else:
            w0 = _packed(tr, self.mesh, initial_guess(problem, self.mesh, guess))
            kind, args = None, {"x0": w0}
            if multipliers and warm is not None:
                w0, lam_x0, lam_g0, _ = transfer(warm, guess.mesh, tr, w0)
                kind, args = "mesh", {"x0": w0, "lam_x0": lam_x0, "lam_g0": lam_g0}
        bounds = {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}
        start = time.perf_counter()
        if self.screen is None:
            nlpsol = self.nlpsol_for(kind, lbg, ubg)
            result = nlpsol(**bounds, **args)
            stats = nlpsol.stats()
        else:
            result, stats = solve_screened(self, kind, bounds, args,
                                           constraints=self._constraints(),
                                           tolerance=self.options.tolerance)
        solve_time = time.perf_counter() - start
        raise_if_interrupted()  # CasADi turns Ctrl-C in IPOPT into a failed solve
        build_time = 0.0 if self._built_reported else self.build_time
        self._built_reported = True
        return self._solution(problem, result, stats, build_time, solve_time)

    def _solution(self, problem, result, stats, build_time, solve_time) -> Solution:
        tr, mesh = self.transcription, self.mesh
        sc, lay = tr.scales, tr.layout
        nx = lay.n_x
        w = np.asarray(result["x"]).ravel() * sc.variables(lay)
        parts = lay.unpack(w)
        t0, tf = parts["t0"], parts["tf"]
        span = tf - t0
        x, u, p = parts["x"], parts["u"], parts["p"]
        t_nodes = t0 + span * mesh.nodes
        # multipliers of the unscaled constraints: scaled ones × objective scale / row scale
        lam = tr.point_rows(result["lam_g"]) * sc.objective
        defect_mult = lam[:nx] / sc.x[:, None]
        first_path = nx + tr.n_dynamics_rows
        path_mult = lam[first_path:] / sc.path[:, None] if sc.path.size else lam[first_path:]
        costates = estimate_costates(mesh, defect_mult, span, None)
        u_nodes = extrapolate_controls(mesh, u) if lay.n_u else np.zeros((0, mesh.n_nodes))
        xdot = node_derivatives(mesh, x, span)
        p_all = np.repeat(p[:, None], mesh.n_nodes, axis=1)
        _, _, lag = tr.point.map(mesh.n_nodes)(x, xdot, u_nodes, t_nodes[None, :], p_all)
        hamiltonian = np.asarray(lag).ravel() + np.sum(costates * xdot, axis=0)
        status = str(stats.get("return_status", "unknown"))
        return Solution(
            status=status,
            success=status in SUCCESS_STATUSES,
            message=advice(status),
            objective=float(result["f"]) * sc.objective,
            t=t_nodes,
            x=x,
            u=u_nodes,
            p=p,
            costates=costates,
            hamiltonian=hamiltonian,
            mesh=mesh,
            problem=problem,
            build_time=build_time,
            solve_time=solve_time,
            iterations=int(stats.get("iter_count", -1)),
            reused=build_time == 0.0,
            path_multipliers=path_mult,
            warm_start=(
                tr,
                np.asarray(result["x"]).ravel(),
                np.asarray(result["lam_x"]).ravel(),
                np.asarray(result["lam_g"]).ravel(),
            ),
        )


def _packed(tr: Transcription, mesh: Mesh, g: dict) -> np.ndarray:
    """The scaled decision vector of an unscaled guess (:func:`initial_guess`)."""
    v0 = _guess_derivative(mesh, g["x"], g["tf"] - g["t0"])
    return tr.layout.pack(g["t0"], g["tf"], g["p"], g["x"], v0, g["u"]) / tr.scales.variables(
        tr.layout)


def _pool():
    """The pool of Solvers :func:`solve` reuses (built on first use)."""
    global _POOL
    if _POOL is None:
        from flexmotion.ocp.pool import SolverPool

        _POOL = SolverPool(size=CACHE_SIZE)
    return _POOL


_POOL = None


def clear_cache() -> None:
    """Forget the Solvers that :func:`solve` keeps for reuse."""
    _pool().clear()


def solve(
    problem: Problem,
    mesh: Mesh,
    *,
    guess=None,
    options: SolverOptions | None = None,
    reuse: bool = True,
    **overrides,
) -> Solution:
    """Transcribe, build and solve in one call (see :class:`Solver` for the options).

    ``options`` (a :class:`~flexmotion.ocp.SolverOptions`) and ``overrides`` (its fields by
    name, ``solve(problem, mesh, tolerance=1e-10)``) as for :class:`Solver`. With
    ``reuse=True`` a Solver built earlier for the same structure, mesh and options is reused
    from a small pool (its scales were set by the first problem it was built for);
    ``solution.reused`` says whether that happened. Pass ``reuse=False`` to always build
    afresh.
    """
    options = SolverOptions.make(options, **overrides)
    if not reuse:
        return Solver(problem, mesh, guess=guess, options=options).solve(problem, guess=guess)
    if not isinstance(mesh, Mesh):
        raise ConfigError(f"`mesh` must be a Mesh, got {type(mesh).__name__}")
    solver, _ = _pool().get(problem, mesh, options, guess=guess)
    return solver.solve(problem, guess=guess)
