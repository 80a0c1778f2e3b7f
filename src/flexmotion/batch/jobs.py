"""The jobs a batch can run on each move, and the reachability check the runner applies.

A job is a small picklable object holding the validated plan configuration of the batch (a
:class:`~flexmotion.planning.config.PlanConfig` with a placeholder move); the robot and any
solver are built lazily, once per worker process, and cached there (:func:`_worker_cache`),
so each move costs only its own solve.

- :class:`EstimateJob` (``batch.job = "estimate"``): the shortest duration of the paper's
  quintic rest-to-rest law along the straight line (eq. 27) that meets the speed, torque,
  torque-rate and elastic-displacement limits, from the rigid inverse dynamics and the
  quasi-static deflection (:func:`flexmotion.planning.guess.quintic_duration`). It is the
  baseline the optimal time is compared with, and takes milliseconds.
- :class:`PlanJob` (``batch.job = "plan"``): the minimum-time optimal control problem of
  docs/model.md §7 (:mod:`flexmotion.planning`).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexmotion.batch.config import BatchConfig, Pose
from flexmotion.batch.results import MoveResult, Task
from flexmotion.errors import ConfigError

__all__ = ["EstimateJob", "PlanJob", "build_job", "plan_config"]

#: Samples of the quintic estimate's trajectory (enough to check its limits to ~0.1 %).
ESTIMATE_SAMPLES = 401
#: A placeholder move that makes the planner's parser validate the batch's planner tables.
_PLACEHOLDER_MOVE = {"units": "m", "start": [0.1875, 0.108253], "goal": [0.2175, 0.108253]}

_CACHE: dict[str, object] = {}


def plan_config(config: BatchConfig):
    """The batch's planner tables validated into a ``PlanConfig`` (placeholder move).

    Raises
    ------
    ConfigError
        On a bad key of ``[robot]``, ``[limits]``, ``[objective]``, ``[mesh]``, ``[solver]``
        (the planner's own message).
    """
    from flexmotion.planning.config import parse_config

    data = {**config.planner, "move": _PLACEHOLDER_MOVE}
    base = None if config.base is None else Path(config.base)
    return parse_config(data, source=config.source, base=base)


def _fingerprint(value) -> str:
    text = json.dumps(value, sort_keys=True, default=repr)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def _worker_cache(key: str, build: Callable[[], object]) -> object:
    """``build()`` once per process and key (robots and solvers are expensive to build)."""
    if key not in _CACHE:
        _CACHE[key] = build()
    return _CACHE[key]


def build_models(plan):
    """(flexible robot, rigid robot, limits) of a ``PlanConfig``, SI."""
    from flexmotion.robots import Robot3RRR, load_parameters, reference_parameters

    options = plan.robot
    if options.parameters == "reference":
        params, limits = reference_parameters()
    else:
        params, limits = load_parameters(options.parameters)
    if options.overrides:
        params = params.replace(**dict(options.overrides))
    if plan.limits:
        limits = limits.replace(**dict(plan.limits))
    robot = Robot3RRR(params, modes=options.modes)
    rigid = Robot3RRR(params, rigid=True)
    return robot, rigid, limits


def _move(move):
    """The planner's Move of a batch move (its start and goal poses)."""
    from flexmotion.planning.config import Move

    return Move(start=move.start, goal=move.goal)


class _RobotJob:
    """What both jobs do with their ``plan`` configuration: build the models, check poses."""

    def models(self):
        """(robot, rigid, limits), built once per worker process."""
        key = "models:" + _fingerprint([repr(self.plan.robot), repr(self.plan.limits)])
        return _worker_cache(key, lambda: build_models(self.plan))

    def check(self, pose: Pose) -> None:
        """``robot.check_pose``: raise WorkspaceError or SingularityError."""
        robot, _, _ = self.models()
        robot.check_pose(np.asarray(pose, dtype=float))


@dataclass(frozen=True)
class EstimateJob(_RobotJob):
    """The quintic baseline's shortest duration for each move (``batch.job = "estimate"``).

    ``t_f`` is the shortest quintic duration meeting every limit; ``active`` the limit that
    sets it; ``verification`` holds, per limit, the duration it alone would allow
    (``duration_<limit>``, s) and the largest ratio value/bound of the sampled trajectory at
    ``t_f`` (``ratio_<limit>``: 1 for the active limit, ≤ 1 for the others). The
    trajectory holds ``t`` (n,), ``tau`` (3, n), ``q`` and ``qd`` (nq, n), ``u`` (3, n).

    Parameters
    ----------
    plan : PlanConfig
        From :func:`plan_config`.
    """

    plan: object
    name: str = "estimate"

    def __call__(self, task: Task) -> MoveResult:
        from flexmotion.planning.guess import quintic_guess
        from flexmotion.planning.verify import derived_quantities, limit_ratios

        robot, rigid, limits = self.models()
        guess = quintic_guess(robot, rigid, _move(task.move), limits, n_t=ESTIMATE_SAMPLES)
        samples = {"tau": guess.tau, "u": guess.u,
                   **derived_quantities(robot, guess.q, guess.qd)}
        ratios = {k: float(v.max()) for k, v in limit_ratios(robot, limits, samples).items()}
        active = max(guess.limiting, key=guess.limiting.get)
        verification = {f"duration_{k}": v for k, v in guess.limiting.items()}
        verification.update({f"ratio_{k}": v for k, v in ratios.items()})
        return MoveResult(
            "solved", t_f=guess.duration, active=active, verification=verification,
            trajectory={"t": guess.t, "tau": guess.tau, "q": guess.q, "qd": guess.qd,
                        "u": guess.u},
        )


@dataclass(frozen=True)
class PlanJob(_RobotJob):
    """The minimum-time optimal plan of each move (``batch.job = "plan"``).

    Parameters
    ----------
    plan : PlanConfig
        From :func:`plan_config`.
    rate_hz : float
        Sample rate of the returned trajectory (Hz).
    verify : bool
        Verify each plan (between nodes and by re-simulation).
    time_limit : float
        Wall-time limit (s) given to IPOPT (``max_wall_time``) for each NLP solve.
    cross_check : bool
        Cross-check each minimum-time plan from a second cold start (``batch.cross_check``).
    """

    plan: object
    rate_hz: float = 1000.0
    verify: bool = True
    time_limit: float = 600.0
    cross_check: bool = True
    name: str = "plan"

    def __call__(self, task: Task) -> MoveResult:
        from flexmotion.batch import planjob

        return planjob.solve(self, task)

    def cost(self, move) -> float:
        """How long planning ``move`` will take, relatively: its quintic duration (s).

        Longer moves need more mesh points: on the paper's robot quintic durations of 55–58 ms
        (the horizontal moves of the benchmark grid) planned in 4–5 s of CPU, those of
        140–158 ms in 8–13 s. ~6 ms per move. inf where the estimate fails (that move first:
        its cost is unknown).
        """
        from flexmotion.errors import FlexmotionError
        from flexmotion.planning.guess import quintic_duration

        robot, rigid, limits = self.models()
        try:
            return quintic_duration(robot, rigid, _move(move), limits)[0]
        except (FlexmotionError, ValueError, ArithmeticError):
            return float("inf")


def build_job(config: BatchConfig):
    """(job, check) for ``config.run.job``; ``check`` is the robot's ``check_pose``.

    Raises
    ------
    ConfigError
        On a bad planner table.
    """
    plan = plan_config(config)
    if config.run.job == "plan":  # refuse an NLP that cannot fit before any worker builds it
        from flexmotion.planning.budget import check_nlp_budget

        check_nlp_budget(plan)
    if config.run.job == "estimate":
        job = EstimateJob(plan)
    elif config.run.job == "plan":
        job = PlanJob(plan, rate_hz=config.run.rate_hz, verify=config.run.verify,
                      time_limit=config.run.time_limit, cross_check=config.run.cross_check)
    else:  # RunOptions validated it; kept for a clear message if a new kind is half-added
        raise ConfigError(f"`batch.job` = {config.run.job!r} has no implementation")
    return job, job.check
