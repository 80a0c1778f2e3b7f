"""The ``plan`` job: one minimum-time optimal plan per move, warm-started when that helps.

Each worker process keeps the :class:`~flexmotion.planning.planner.Planner` of its job
(``_WORKER_PLANNER``): the NLPs and IPOPT are built by the first move and re-solved with new
bounds and guesses by every later one (the Planner's Solver pool).

Warm start. A neighbouring solved move (start s₀ → goal g₀, trajectory η₀(t), t ∈ [0, T₀])
seeds a new move s → g through the affine shift

    η(t) = η₀(t) + (1 − σ(t))·(s − s₀) + σ(t)·(g − g₀),
    σ(t) = clip(⟨η₀(t) − s₀, g₀ − s₀⟩ / |g₀ − s₀|², 0, 1),

(σ is the progress of the old move along its own chord), which starts at s and ends at g at
rest, keeps the old torques, curvatures and duration T₀, and is differentiated for the
rates. Continuation from a neighbouring solution is the standard way to solve a family of
related NLPs (Betts, *Practical Methods for Optimal Control and Estimation Using Nonlinear
Programming*, SIAM 2010, §4.9). If the warm-started solve does not converge the move is
solved again from the cold quintic guess, so a warm start costs at most one extra solve.
The paper's quintic at the neighbour's optimal duration is *not* a useful warm start: it
violates the limits badly at that duration (measured: 500–800 IPOPT iterations against
40–70 cold).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from flexmotion.batch.results import MoveResult, Task, WarmStart
from flexmotion.errors import SingularityError, WorkspaceError
from flexmotion.planning.diagnose import cross_check_minimum
from flexmotion.planning.guess import QuinticGuess
from flexmotion.planning.layout import StateLayout

__all__ = ["shifted_guess", "solve"]

#: IPOPT statuses that mean "stopped by the time limit".
TIME_STATUSES = ("Maximum_WallTime_Exceeded", "Maximum_CpuTime_Exceeded")
#: Smallest chord (m) of a seed move for the progress σ to be defined.
MIN_CHORD_M = 1e-9
#: A limit "binds" when the plan comes within this fraction of it (the bound back-off keeps
#: plans up to ~1 % inside the limits they ride).
BINDING_MARGIN = 0.02
#: Share of the worker's wall-time limit a move's plans may take before the Planner stops its
#: solves (the rest leaves room to verify, write the diagnosis and return the result).
WALL_SHARE = 0.8
#: The worker's Planner: (what it was made for, the Planner). One job per worker process.
_WORKER_PLANNER: dict = {}


def shifted_guess(seed: WarmStart, seed_start, seed_goal, start, goal) -> QuinticGuess:
    """The seed's trajectory moved to start at ``start`` and end at ``goal`` (see above).

    Parameters
    ----------
    seed : WarmStart
        Its trajectory needs ``t`` (n,), ``tau`` (3, n), ``q``, ``qd`` (nq, n), ``u`` (3, n).
    seed_start, seed_goal, start, goal : sequence of 3 float
        Poses (m, m, rad) of the seed move and of the new move.
    """
    data = seed.trajectory
    t = np.asarray(data["t"], dtype=float)
    q = np.array(data["q"], dtype=float)
    layout = StateLayout(nq=q.shape[0])
    pose = layout.pose_of(q)  # a view: shifted in place
    s0, g0 = np.asarray(seed_start, dtype=float), np.asarray(seed_goal, dtype=float)
    chord = g0 - s0
    length2 = float(chord @ chord)
    if length2 < MIN_CHORD_M**2:
        sigma = t / t[-1]
    else:
        sigma = np.clip((chord @ (pose - s0[:, None])) / length2, 0.0, 1.0)
    sigma[0], sigma[-1] = 0.0, 1.0
    offset = ((np.asarray(start) - s0)[:, None] * (1.0 - sigma)
              + (np.asarray(goal) - g0)[:, None] * sigma)
    pose += offset
    qd = np.array(data["qd"], dtype=float)
    pose_rate = layout.pose_of(qd)
    pose_rate += np.gradient(offset, t, axis=1)
    qd[:, [0, -1]] = 0.0  # rest at both ends
    qdd = np.gradient(qd, t, axis=1)
    # torque rates (drop accelerations if any)
    u = layout.torque_rate(np.asarray(data["u"], dtype=float))
    return QuinticGuess(t=t, tau=np.asarray(data["tau"], dtype=float), q=q, qd=qd, qdd=qdd,
                     u=u, duration=float(t[-1]), limiting={})


def _planner(job):
    """The worker's Planner for the job's configuration (made by its first move)."""
    from flexmotion.planning.planner import planner_for
    from flexmotion.planning.problem import PATH_SINGULARITY_BOUND

    robot, _, limits = job.models()
    plan = job.plan
    solver = plan.solver
    # The worker enforces the time limit inside IPOPT too (the alarm cannot stop C code).
    ipopt = dict(solver.ipopt)
    ipopt.setdefault("max_wall_time", float(job.time_limit))
    solver = replace(solver, ipopt=tuple(sorted(ipopt.items())))
    bound = plan.robot.singularity_bound
    bound = PATH_SINGULARITY_BOUND if bound is None else bound
    key = (robot.params, limits, plan.robot.modes, plan.objective, plan.mesh, solver,
           job.rate_hz, bound)
    if _WORKER_PLANNER.get("key") != key:
        _WORKER_PLANNER.update(key=key, planner=planner_for(
            robot.params, limits, modes=plan.robot.modes, objective=plan.objective,
            singularity_bound=bound,
            mesh=plan.mesh, solver=solver, rate_hz=job.rate_hz))
    return _WORKER_PLANNER["planner"]


def _warm_plan(planner, move, seed: WarmStart, *, verify: bool, deadline):
    """Plan ``move`` from the shifted seed: :meth:`Planner.plan` with another first guess.

    Everything after the first solve (time box, refinement, verification, bound back-off,
    diagnosis) is the Planner's own, so the warm and the cold path are the same code.
    """
    shifted = shifted_guess(seed, seed.start, seed.goal, move.start, move.goal)
    # The seed was sampled between its nodes, where its polynomials may overshoot the bounds
    # a guess must respect: guess() clips torques, torque rates and (n = 1) curvatures.
    guess = planner.problem_builder.guess(shifted, planner.limits)
    result = planner.plan(move, guess=guess, verify=verify, deadline=deadline)
    return replace(result, guess={**result.guess, "warm_start_duration_s": guess.final_time})


def _binding(result) -> str | None:
    """The limit that binds the plan.

    With a verification: the limit of docs/model.md §5 whose largest value/bound (on the
    re-simulation, located between samples, or on the exported table) is highest, if within
    ``BINDING_MARGIN`` of its bound (after a bound back-off no node sits exactly at the true
    limit). Without: the limit active at the most nodes.
    """
    from flexmotion.planning.verify import LIMIT_NAMES, active_constraints

    if result.verification is not None:
        excess = {name: value for name, value in result.verification.worst_excess().items()
                  if name in LIMIT_NAMES}
        name = max(excess, key=excess.get)
        return name if excess[name] >= -BINDING_MARGIN else None
    nodes: dict[str, int] = {}
    for entry in active_constraints(result.robot, result.limits, result.solution):
        nodes[entry["constraint"]] = nodes.get(entry["constraint"], 0) + entry["nodes"]
    return max(nodes, key=nodes.get) if nodes else None


def _figures(result, warm_used: bool, warm_failed: bool) -> dict[str, float]:
    figures = {
        "nlp_solves": float(len(result.mesh_history)),
        "mesh_points": float(result.solution.mesh.n_points),
        "guess_duration": float(result.guess.get("duration_s", math.nan)),
        "build_time": float(result.timings.get("build", 0.0)),
        "verify_time": float(result.timings.get("verify", 0.0)),
        "warm_started": float(warm_used),
        "warm_start_failed": float(warm_failed),
    }
    v = result.verification
    if v is not None:
        figures.update(passed=float(v.passed), pose_error=v.pose_error,
                       angle_error=v.angle_error,
                       residual_position=v.residual_motion.get("position", math.nan))
        figures.update({f"violation_{k}": float(x) for k, x in v.max_violation.items()})
        figures.update({f"violation_sim_{k}": float(x)
                        for k, x in v.max_violation_simulated.items()})
    return figures


def _trajectory(result, rate_hz: float) -> dict[str, np.ndarray]:
    """The plan sampled at ``rate_hz`` (and at t_f)."""
    from flexmotion.planning.verify import sample_solution

    t_f = result.t_f
    t = np.append(np.arange(0.0, t_f, 1.0 / rate_hz), t_f)
    samples = sample_solution(result.robot, result.solution, t)
    out = {name: samples[name] for name in ("t", "tau", "q", "qd", "theta")}
    controls, layout = samples["u"], StateLayout(nq=result.robot.nq)
    out["u"] = layout.torque_rate(controls)
    if controls.shape[0] == layout.n_controls:  # the default formulation's accelerations
        out["qdd"] = layout.acceleration(controls)
    return out


def _iterations(result) -> int:
    return int(sum(h["iterations"] or 0 for h in result.mesh_history))


def solve(job, task: Task) -> MoveResult:
    """Plan ``task.move`` with ``job`` (a :class:`~flexmotion.batch.jobs.PlanJob`)."""
    from flexmotion.planning.config import Move

    planner = _planner(replace(job, time_limit=task.time_limit))
    move = Move(start=task.move.start, goal=task.move.goal)
    # One budget for the move's plans, ending before the worker's wall-time limit so a move
    # that cannot be planned ends with its reason, not by the limit.
    deadline = planner.deadline(wall=WALL_SHARE * task.time_limit)
    result, warm_used, warm_failed, note, wasted = None, False, False, "", 0
    if task.warm_start is not None:
        try:
            result = _warm_plan(planner, move, task.warm_start, verify=job.verify,
                                deadline=deadline)
        except (WorkspaceError, SingularityError):
            raise  # the move itself is not usable: no cold start can help
        except Exception as exc:  # noqa: BLE001 - a seed that does not fit falls back to cold
            note = f"warm start not usable ({type(exc).__name__}: {exc}); solved cold. "
        warm_used = result is not None and result.nlp_success
        warm_failed = not warm_used
        if warm_failed:
            wasted = 0 if result is None else _iterations(result)
            result = None
    if result is None:
        result = planner.plan(move, verify=job.verify, deadline=deadline)
    iterations = _iterations(result) + wasted  # what the move cost, failed seed included
    check = None
    if job.cross_check:  # a second cold start; the lower minimum is kept (as the CLI does)
        checked = cross_check_minimum(planner, move, result, verify=job.verify,
                                      deadline=deadline)
        check = checked.guess.get("cross_check")
        if check is not None:
            iterations += check["iterations"]
            if check["adopted"]:
                iterations += _iterations(checked)
            result = checked
    figures = _figures(result, warm_used, warm_failed)
    if check is not None:
        figures.update(cross_check_t_f=check["t_f_s"],
                       cross_check_adopted=float(check["adopted"]))
    if not result.nlp_success:
        from flexmotion.ocp.solution import INFEASIBLE_STATUSES

        status = ("infeasible" if result.status in INFEASIBLE_STATUSES
                  else "timeout" if result.status in TIME_STATUSES else "failed")
        return MoveResult(status, iterations=iterations,
                          message=note + result.failure_reason(), verification=figures)
    return MoveResult(
        "solved" if result.success else "unverified",
        t_f=result.t_f, iterations=iterations, active=_binding(result),
        message=note + (result.failure_reason()
                        or f"{result.status}; refinement: {result.refinement}"),
        verification=figures, trajectory=_trajectory(result, job.rate_hz),
    )
