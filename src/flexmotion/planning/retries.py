"""Plans that IPOPT failed, retried from other guesses; minimum-time plans cross-checked.

The point-to-point problem is non-convex: IPOPT may fail from one starting point and
converge from another, or converge to a slower local minimum. :func:`plan_with_retries`
retries a failed solve from quintics of other durations, and :func:`cross_check_minimum`
solves a converged minimum-time plan's starting mesh again from a shorter quintic and
re-plans from it when that finds a lower t_f (multi-start, as for any local NLP method:
Betts, *Practical Methods for Optimal Control and Estimation Using Nonlinear
Programming*, SIAM 2010, §1.11).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

from flexmotion.errors import ConfigError

__all__ = ["CROSS_CHECK_FACTOR", "CROSS_CHECK_RTOL", "RETRY_FACTORS", "cross_check_minimum",
           "plan_with_retries"]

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
    # One CPU budget for the whole move: the first plan, its retries and the cross-check.
    plan_options.setdefault("deadline", planner.deadline())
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
                         verify=False, deadline=plan_options.get("deadline"))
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

