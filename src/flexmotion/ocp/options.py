"""The options of one NLP solve, shared by :class:`~flexmotion.ocp.Solver`, ``solve`` and
mesh refinement: one frozen, hashable, validated record (a Solver pool keys on it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any, Literal

from flexmotion.errors import ConfigError
from flexmotion.ocp.derivatives import COMPILE_DERIVATIVES
from flexmotion.ocp.screening import check_margin
from flexmotion.ocp.transcription import DERIVATIVES, STATE_DERIVATIVES

__all__ = ["DEFAULT_MAX_ITERATIONS", "DEFAULT_TOLERANCE", "SolverOptions"]

DEFAULT_TOLERANCE = 1e-8  # IPOPT `tol` (scaled NLP error).
DEFAULT_MAX_ITERATIONS = 3000  # IPOPT `max_iter`.


@dataclass(frozen=True)
class SolverOptions:
    """How an NLP is built and solved (keyword-only, validated, hashable).

    Parameters
    ----------
    derivatives : {"structured", "casadi"}
        "structured": per-point symbolic Jacobians/Hessians scattered into the NLP's (fast to
        build and to evaluate; the default). "casadi": CasADi differentiates the whole NLP.
    expand : bool
        With ``derivatives="casadi"`` only: expand the NLP to SX before differentiating.
    threads : int
        Evaluate the per-point functions and derivatives on this many threads.
    tolerance : float
        IPOPT ``tol``.
    max_iterations : int
        IPOPT ``max_iter``.
    objective_scale : float, optional
        Override the automatic objective scale (|J| at the guess).
    verbose : bool
        Print IPOPT's iteration log (print_level 5) instead of nothing.
    callback : callable, optional
        Called as ``callback(Progress)`` after every IPOPT iteration; return True to stop the
        solve (status "User_Requested_Stop").
    max_wall_time : float, optional
        Wall-clock limit of each solve (s), IPOPT ``max_wall_time``; a solve that hits it
        returns status ``Maximum_WallTime_Exceeded`` with its last iterate.
    ipopt_options : mapping or tuple of (name, value), optional
        Passed through to IPOPT unchanged (``{"mu_strategy": "monotone"}``); wins over the
        options above. Stored as a sorted tuple of pairs (see :attr:`ipopt`). Options IPOPT
        rejects raise ConfigError when a Solver is built.
    state_derivatives : {"auto", "lifted", "eliminated"}
        Whether the state derivatives are NLP variables (see
        :func:`flexmotion.ocp.transcription.transcribe`).
    compile_derivatives : {"auto", "prefetch", "never"}
        When the per-point Jacobian and Hessian run as compiled C (see
        :func:`flexmotion.ocp.transcription.transcribe`): "auto" on meshes large enough to
        be worth it; "prefetch" also starts compiling in the background on a smaller mesh,
        for the larger meshes that follow (mesh refinement); "never" keeps CasADi's VM.
    path_screening : float, optional
        A Solver built from a Solution on another mesh leaves out the inequality path rows
        whose slack at that guess exceeds this margin (scaled units: 0.1 = 10 % of the
        bound) and checks them after each solve, re-solving with any that fail
        (:mod:`flexmotion.ocp.screening`). None (default): every row.
    """

    derivatives: Literal["structured", "casadi"] = "structured"
    expand: bool = True
    threads: int = 1
    tolerance: float = DEFAULT_TOLERANCE
    max_iterations: int = DEFAULT_MAX_ITERATIONS
    objective_scale: float | None = None
    verbose: bool = False
    callback: Callable | None = None
    max_wall_time: float | None = None
    ipopt_options: tuple[tuple[str, Any], ...] = ()
    state_derivatives: Literal["auto", "lifted", "eliminated"] = "auto"
    compile_derivatives: Literal["auto", "prefetch", "never"] = "auto"
    path_screening: float | None = None

    def __post_init__(self):
        ipopt = self.ipopt_options
        if ipopt is None:
            ipopt = ()
        if isinstance(ipopt, Mapping):
            ipopt = tuple(ipopt.items())
        if not isinstance(ipopt, tuple | list) or not all(
            isinstance(pair, tuple | list) and len(pair) == 2 and isinstance(pair[0], str)
            for pair in ipopt
        ):
            raise ConfigError(f"`ipopt_options` must be a mapping, got {self.ipopt_options!r}")
        object.__setattr__(self, "ipopt_options", tuple(sorted((k, v) for k, v in ipopt)))
        if not (
            isinstance(self.tolerance, int | float)
            and math.isfinite(self.tolerance)
            and self.tolerance > 0
        ):
            raise ConfigError(f"`tolerance` must be > 0, got {self.tolerance!r}")
        iterations = self.max_iterations
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 0:
            raise ConfigError(f"`max_iterations` must be an integer ≥ 0, got {iterations!r}")
        wall = self.max_wall_time
        if wall is not None and (
            isinstance(wall, bool)
            or not isinstance(wall, int | float)
            or not (math.isfinite(wall) and wall > 0)
        ):
            raise ConfigError(
                f"`max_wall_time` must be a finite number of seconds > 0 or None, got {wall!r}"
            )
        if self.callback is not None and not callable(self.callback):
            raise ConfigError(f"`callback` must be callable or None, got {self.callback!r}")
        if self.derivatives not in DERIVATIVES:
            raise ConfigError(
                f"`derivatives` must be one of {DERIVATIVES}, got {self.derivatives!r}"
            )
        if self.state_derivatives not in STATE_DERIVATIVES:
            raise ConfigError(
                f"`state_derivatives` must be one of {STATE_DERIVATIVES}, "
                f"got {self.state_derivatives!r}"
            )
        if self.compile_derivatives not in COMPILE_DERIVATIVES:
            raise ConfigError(
                f"`compile_derivatives` must be one of {COMPILE_DERIVATIVES}, "
                f"got {self.compile_derivatives!r}"
            )
        check_margin(self.path_screening)
        threads = self.threads
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ConfigError(f"`threads` must be an integer ≥ 1, got {threads!r}")
        for name in ("expand", "verbose"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"`{name}` must be a bool, got {getattr(self, name)!r}")

    @property
    def ipopt(self) -> dict:
        """The pass-through IPOPT options as a dict."""
        return dict(self.ipopt_options)

    def with_ipopt(self, extra: Mapping) -> SolverOptions:
        """These options with ``extra`` IPOPT options added (the ones here win)."""
        return replace(self, ipopt_options={**dict(extra), **self.ipopt})

    @classmethod
    def make(cls, options: SolverOptions | None = None, **overrides) -> SolverOptions:
        """``options`` (default ``SolverOptions()``) with the named fields replaced.

        Raises ConfigError for a name that is not a field.
        """
        base = cls() if options is None else options
        if not isinstance(base, SolverOptions):
            raise ConfigError(f"`options` must be a SolverOptions, got {type(base).__name__}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ConfigError(
                f"unknown solver option(s) {unknown}; valid names: {sorted(names)}"
            )
        return replace(base, **overrides) if overrides else base
