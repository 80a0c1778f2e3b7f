"""Forward simulation of the robot's equations of motion under given drive torques.

``simulate_torques`` integrates M(q)·q̈ + c(q, q̇) + K·q + D·q̇ = J_θ(q)ᵀ·τ(t) (docs/model.md §4)
as the first-order system z = (q, q̇), ż = (q̇, robot.forward_dynamics(q, q̇, τ)) with
``scipy.integrate.solve_ivp``. The right-hand side and its Jacobian ∂ż/∂z are one expanded
CasADi SX function each, built once per robot and evaluated once per call, so the cost per
step is a single compiled-graph evaluation, not a Python loop over joints; the implicit
methods (Radau, BDF, LSODA) get the exact Jacobian.

The shared machinery (:func:`integrate_segments`, :class:`SimulationResult`) also serves the
servo simulations of :mod:`flexmotion.sim.servo`.
"""

from __future__ import annotations

import math
import time
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from flexmotion.errors import ConfigError, ModelError

__all__ = ["METHODS", "FastFunction", "SimulationResult", "integrate_segments", "simulate_torques"]

METHODS = ("Radau", "BDF", "LSODA", "DOP853", "RK45")  # solve_ivp methods offered
IMPLICIT_METHODS = frozenset({"Radau", "BDF", "LSODA"})  # those that use a Jacobian

_FUNCTIONS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def cached(robot, key: str, build: Callable[[], object]):
    """``build()`` once per (robot, key); robots that cannot be weak-referenced rebuild."""
    try:
        store = _FUNCTIONS.setdefault(robot, {})
    except TypeError:
        return build()
    if key not in store:
        store[key] = build()
    return store[key]


def check_method(method: str) -> str:
    if method not in METHODS:
        raise ConfigError(f"`method` must be one of {METHODS}, got {method!r}")
    return method


def check_tolerances(rtol: float, atol: float) -> None:
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"`{name}` must be a positive number, got {value!r}")


class FastFunction:
    """Numeric evaluation of a CasADi function through its memory buffers.

    ``Function.buffer()`` binds NumPy arrays to the inputs and outputs once, so one call costs
    well under a microsecond instead of the ~20 µs of the DM-converting ``__call__``. Every
    output is densified at build time, so each comes back as a full column-major array.
    """

    def __init__(self, fun: ca.Function) -> None:
        dense = densified(fun) if fun.is_a("SXFunction") else fun
        if not all(dense.sparsity_out(i).is_dense() for i in range(dense.n_out())):
            raise ModelError(f"FastFunction needs an SX Function or dense outputs; "
                             f"{fun.name()!r} is neither")
        self._inputs = [np.zeros(dense.nnz_in(i)) for i in range(dense.n_in())]
        self._outputs = [np.zeros(dense.nnz_out(i)) for i in range(dense.n_out())]
        self._shapes = [dense.size_out(i) for i in range(dense.n_out())]
        self._buffer, self._trigger = dense.buffer()
        for i, a in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self._outputs):
            self._buffer.set_res(i, memoryview(a))
        self.function = dense

    def __call__(self, *args) -> list[np.ndarray]:
        """Outputs for NumPy inputs, each a fresh array of the output's shape."""
        for buf, value in zip(self._inputs, args, strict=True):
            value = np.asarray(value)
            buf[:] = value if value.ndim <= 1 else value.ravel(order="F")
        self._trigger()
        return [o.reshape(s, order="F").copy() if s[1] > 1 else o.copy()
                for o, s in zip(self._outputs, self._shapes, strict=True)]


def densified(fun: ca.Function) -> ca.Function:
    """The SX Function ``fun`` with every output dense (same instructions)."""
    sx_in = [ca.SX.sym(f"a{i}", fun.sparsity_in(i)) for i in range(fun.n_in())]
    return ca.Function(fun.name(), sx_in, [ca.densify(o) for o in fun.call(sx_in)])


class Compiled:
    """SX functions densified, and compiled to C in one library once they are worth it.

    A simulation evaluates its right-hand side at every integrator call (~3500 per simulated
    move of the paper's case, ~2000 instructions each): compiled at the planner's flags an
    evaluation takes ~3 µs instead of ~20 µs in CasADi's virtual machine, with the same
    numbers. The library is cached on disk (:mod:`flexmotion.ocp.compiled`): found there,
    it is loaded at once (~1 ms); else gcc compiles it (~0.2 s per function set) when the
    set is asked for the ``after``-th time in this process — a robot simulated once or
    twice (a model-error sweep builds a robot per error) keeps the virtual machine rather
    than pay the compiler for one run. Without a compiler the virtual machine runs them.
    """

    def __init__(self, *functions: ca.Function, after: int) -> None:
        from flexmotion.ocp.library import Library

        self.dense = tuple(densified(f) for f in functions)
        self._library = Library(self.dense)
        self._after = after
        self._asked = 0

    def functions(self) -> tuple[ca.Function, ...]:
        """The compiled functions when loaded or worth compiling now, else the dense SX ones."""
        from flexmotion.ocp.derivatives import COMPILER, JIT_FLAGS

        self._asked += 1
        built = self._library.functions(worth=self._asked >= self._after, prefetch=False,
                                        compiler=COMPILER, flags=JIT_FLAGS)
        return built or self.dense


def torque_dynamics(robot) -> tuple[Compiled, ca.Function]:
    """(rhs, jac): ż(z, τ) and ∂ż/∂z for z = (q, q̇), cached per robot.

    The right-hand side is compiled from its first use (:class:`Compiled`: a plan's
    verification simulates its robot twice); the Jacobian, asked a few times per
    simulation, stays in the virtual machine (its ~9000 instructions take ~1 s to compile).
    """

    def build():
        nq, n_a = robot.nq, robot.theta.size1_out(0)
        z = ca.SX.sym("z", 2 * nq)
        tau = ca.SX.sym("tau", n_a)
        q, qd = z[:nq], z[nq:]
        zdot = ca.vertcat(qd, robot.forward_dynamics(q, qd, tau))
        rhs = Compiled(ca.Function("torque_rhs", [z, tau], [zdot]).expand(), after=1)
        jac = ca.Function("torque_jac", [z, tau], [ca.jacobian(zdot, z)]).expand()
        return rhs, jac

    return cached(robot, "torque_dynamics", build)


class _PiecewiseSolution:
    """Dense output over consecutive segments, each a scipy ``OdeSolution``."""

    def __init__(self, pieces: Sequence[tuple[float, float, object]]) -> None:
        self.pieces = list(pieces)

    def __call__(self, t) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        out = None
        for i, (t0, t1, sol) in enumerate(self.pieces):
            last = i == len(self.pieces) - 1
            mask = (t >= t0) & ((t <= t1) if last else (t < t1))
            if i == 0:
                mask |= t < t0
            if last:
                mask |= t > t1
            if np.any(mask):
                values = np.atleast_2d(sol(t[mask]).T).T
                if out is None:
                    out = np.empty((values.shape[0], t.size))
                out[:, mask] = values
        return out


@dataclass(frozen=True)
class SimulationResult:
    """A simulated motion.

    Attributes
    ----------
    t : ndarray, shape (n_t,)
        Output times (s).
    q, qd : ndarray, shape (nq, n_t)
        Generalized coordinates and rates.
    torque : ndarray, shape (n_a, n_t)
        Link-side drive torque actually applied (N·m).
    duration : float or None
        End of the commanded move t_f (s); after it the simulation measures residual
        vibration. None for a bare torque simulation.
    servo, method : str
        Which servo model and which ``solve_ivp`` method produced it.
    wall_time : float
        Integration time (s).
    nfev, njev : int
        Right-hand-side and Jacobian evaluations.
    name : str
        The trajectory's label.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    torque: np.ndarray
    duration: float | None
    servo: str
    method: str
    wall_time: float
    nfev: int
    njev: int
    name: str = ""
    _dense: Callable[[np.ndarray], np.ndarray] | None = field(default=None, repr=False)
    _states: Callable[[np.ndarray], tuple[np.ndarray, ...]] | None = field(default=None,
                                                                           repr=False)

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray]:
        """Dense (q, q̇) at times ``t``: shape (nq,) each for scalar t, else (nq, n)."""
        scalar = np.ndim(t) == 0
        z = self._dense(np.atleast_1d(t))
        q, qd, _ = self._states(z)
        return (q[:, 0], qd[:, 0]) if scalar else (q, qd)


def integrate_segments(
    rhs: ca.Function,
    jac: ca.Function,
    parameters: Callable[[float], np.ndarray],
    z0: np.ndarray,
    breaks: Sequence[float],
    *,
    method: str,
    rtol: float,
    atol,
    t_eval: np.ndarray | None,
    max_step: float = math.inf,
) -> tuple[np.ndarray, np.ndarray, _PiecewiseSolution, int, int, float]:
    """Integrate ż = rhs(z, p(t)) over consecutive segments between ``breaks``.

    Splitting at the breaks (e.g. the end of the move, where the command's derivatives may
    jump) keeps the integrator from stepping across a kink. Returns (t, z, dense, nfev,
    njev, wall_time) with z of shape (n_z, n_t).
    """
    check_method(method)
    counts = {"jev": 0}

    rhs_fast, jac_fast = FastFunction(rhs), FastFunction(jac)

    def f(t, z):
        return rhs_fast(z, parameters(t))[0]

    def j(t, z):
        counts["jev"] += 1
        return jac_fast(z, parameters(t))[0]

    z = np.asarray(z0, dtype=float)
    t_out, z_out, pieces, nfev = [], [], [], 0
    start = time.perf_counter()
    for i, (t0, t1) in enumerate(zip(breaks[:-1], breaks[1:], strict=True)):
        last = i == len(breaks) - 2
        if t_eval is None:
            grid = None
        else:
            grid = t_eval[(t_eval >= t0) & ((t_eval <= t1) if last else (t_eval < t1))]
        sol = solve_ivp(f, (t0, t1), z, method=method, t_eval=grid, dense_output=True,
                        rtol=rtol, atol=atol, max_step=max_step,
                        **({"jac": j} if method in IMPLICIT_METHODS else {}))
        if not sol.success:
            raise ModelError(f"simulation failed at t = {sol.t[-1]:.6g} s with {method}: "
                             f"{sol.message}; try method='Radau' or looser tolerances")
        nfev += sol.nfev
        keep = slice(None) if (i == 0 or t_eval is not None) else slice(1, None)
        t_out.append(sol.t[keep])
        z_out.append(sol.y[:, keep])
        pieces.append((t0, t1, sol.sol))
        z = sol.sol(t1)
    wall = time.perf_counter() - start
    return (np.concatenate(t_out), np.concatenate(z_out, axis=1), _PiecewiseSolution(pieces),
            nfev, counts["jev"], wall)


def simulate_torques(
    robot,
    torque: Callable[[float], np.ndarray],
    t_span: tuple[float, float],
    q0,
    qd0,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    t_eval=None,
    method: str = "LSODA",
) -> SimulationResult:
    """Integrate the equations of motion under a prescribed link-side torque τ(t).

    Parameters
    ----------
    robot : Robot3RRR
        Any model with ``nq``, ``theta`` and ``forward_dynamics`` (CasADi functions).
    torque : callable
        t → τ (n_a,) link-side drive torque (N·m).
    t_span : (float, float)
        Start and end time (s).
    q0, qd0 : array_like, shape (nq,)
        Initial coordinates and rates.
    rtol, atol : float
        ``solve_ivp`` tolerances.
    t_eval : array_like or None
        Output times; None returns the integrator's own steps.
    method : str
        One of :data:`METHODS`; the implicit ones get the exact Jacobian. The default LSODA
        (ODEPACK, switching between Adams and BDF when the problem turns stiff) is stiff-capable
        and, on the 3RRR at the default tolerances, ~30× faster than scipy's Radau, with a
        final-state error of ~4e-9 relative against ~3e-12 for Radau
        (``benchmarks/simulation.py``); pass ``method="Radau"`` for the tighter answer.

    Returns
    -------
    SimulationResult
        ``t`` (n_t,), ``q`` and ``qd`` (nq, n_t), ``torque`` (n_a, n_t), and dense output
        ``result(t)``.
    """
    check_method(method)
    check_tolerances(rtol, atol)
    nq, n_a = robot.nq, robot.theta.size1_out(0)
    q0 = np.asarray(q0, dtype=float).reshape(-1)
    qd0 = np.asarray(qd0, dtype=float).reshape(-1)
    if q0.shape != (nq,) or qd0.shape != (nq,):
        raise ConfigError(f"`q0` and `qd0` must have shape ({nq},), got {q0.shape} and "
                          f"{qd0.shape}")
    t0, t1 = (float(v) for v in t_span)
    if not t1 > t0:
        raise ConfigError(f"`t_span` must be increasing, got {t_span!r}")
    if t_eval is not None:
        t_eval = np.asarray(t_eval, dtype=float)
    rhs_set, jac = torque_dynamics(robot)
    (rhs,) = rhs_set.functions()

    def tau_of(t: float) -> np.ndarray:
        return np.asarray(torque(t), dtype=float).reshape(n_a)

    t, z, dense, nfev, njev, wall = integrate_segments(
        rhs, jac, tau_of, np.concatenate([q0, qd0]), (t0, t1), method=method, rtol=rtol,
        atol=atol, t_eval=t_eval)
    tau = np.stack([tau_of(ti) for ti in t], axis=1)

    def states(zz: np.ndarray):
        return zz[:nq], zz[nq:], None

    return SimulationResult(t=t, q=z[:nq], qd=z[nq:], torque=tau, duration=None,
                            servo="torque", method=method, wall_time=wall, nfev=nfev,
                            njev=njev, _dense=dense, _states=states)
