"""Plan a minimum-time (or other-objective) move of a 3RRR robot, and verify it.

:class:`Planner` holds, for one robot, one limit structure and one objective, the problem
callables and a :class:`~flexmotion.ocp.SolverPool` of built Solvers (the starting mesh's
pinned, the few most recent refined ones); every move, sweep point or batch job re-solves
them with new bounds and guesses (the NLP graph is the same), so only the first move pays
the build. A caller that plans many moves keeps its Planner (:func:`planner_for` makes one
from a configuration's pieces).

:meth:`Planner.plan` reads as the steps of a plan, each on one :class:`PlanRun`:

1. **guess** — the quintic of paper eq. (27) scaled to the limits
   (:mod:`flexmotion.planning.guess`), solved on the starting mesh (the paper's 6 × 10);
2. **time box** — re-centre the free final-time box while t_f sits on its lower end;
3. **refine** — ocp's refinement pipeline (:class:`flexmotion.ocp.RefinementPipeline`)
   with the robot's dynamics error as its estimate (:mod:`flexmotion.planning.accuracy`);
4. **verify** — re-simulation and the exported table (:mod:`flexmotion.planning.verify`);
5. **back-off** — bounded tightening of the bounds a plan exceeds between nodes
   (:mod:`flexmotion.planning.backoff`).

Every problem keeps the robot's singularity measure above ``singularity_bound`` along the
whole move (:meth:`~flexmotion.planning.problem.PointToPoint._singularity_rows`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flexmotion import ocp
from flexmotion.errors import ConfigError, ModelError
from flexmotion.ocp.transfer import shared_fraction
from flexmotion.planning import backoff
from flexmotion.planning.accuracy import DynamicsError
from flexmotion.planning.config import (
    MeshOptions,
    Move,
    ObjectiveOptions,
    SolverOptions,
)
from flexmotion.planning.deadline import MOVE_CPU_BUDGET, Deadline
from flexmotion.planning.guess import QuinticGuess, quintic_guess
from flexmotion.planning.ipopt_policy import PLANNER_IPOPT, check_ordered
from flexmotion.planning.problem import PATH_SINGULARITY_BOUND, PointToPoint
from flexmotion.planning.result import PlanResult
from flexmotion.planning.singular import check_line_crossings
from flexmotion.planning.verify import Verification, active_constraints, verify_plan

__all__ = ["Deadline", "PlanResult", "PlanRun", "Planner", "planner_for"]

#: Points on the straight line from start to goal checked for reachability.
LINE_CHECKS = 21
#: IPOPT iteration cap of the NLPs on refined meshes. Converging refined solves took 1–43
#: iterations (paper case 22/16/19/12/1; benchmarks/workspace.py moves 19–43); a primal start
#: that wanders off to another local minimum runs on: the first refined mesh of the move
#: (187.5, 108.3) → (167.5, 48.3) mm took 193 iterations to a t_f of 190.1 ms, while the
#: 6 × 10 solution it started from, and the rescue below from it, have 132.6 ms.
REFINED_MAX_ITERATIONS = 100
#: A refined NLP that fails is solved again from the previous mesh's primal-dual point
#: (the rescue of :meth:`Planner._refine`), and refinement goes on from it, at most this
#: many times per plan. Measured on the move above (first refined mesh, 148 points, primal
#: start stopped at 100 iterations): the primal-dual start converged in 58 iterations
#: (2.5 s CPU, t_f 132.55 ms); a uniform split of the previous mesh's intervals, from the
#: primal point, in 65 (3.6 s, 132.57 ms). When the primal-dual start fails too (seen on a
#: workspace move: a 515-point mesh from a 140-point solution, both starts stopped at 100
#: iterations), that split is tried (:func:`halved_mesh`), a smaller step from the same point.
RESCUES = 3
#: LGR points per interval on refined meshes (new intervals start at the first, grow to the
#: second): low degrees keep the per-interval KKT blocks small (measured on the paper's case:
#: (4, 8) converged in fewer points than (3, 14)).
REFINED_DEGREES = (4, 8)
#: Safety factor on the error of intervals that miss the tolerance (``Refinement.margin``):
#: on the paper case 10 converged in 4 refinements (467 points), 1 in 8 (405 points), 30 and
#: 100 in 4.
REFINE_MARGIN = 10.0
#: IPOPT options of the refined meshes on top: bound multipliers from μ/slack instead of 1
#: took 16 + 19 + 21 + 19 instead of 17 + 22 + 21 + 21 iterations on the paper case (t_f
#: within 4e-9 relative). No least-squares estimate of the constraint multipliers: IPOPT
#: discarded it anyway (same iterates), and it cost one more factorisation per mesh (-4 %).
REFINED_IPOPT = {"bound_mult_init_method": "mu-based", "constr_mult_init_max": 0.0}
#: ``Refinement.primal_dual_share``: a refined mesh that keeps at least this fraction of the
#: last mesh's intervals starts from the last solution's primal-dual point
#: (:mod:`flexmotion.ocp.transfer`), else from its primal point alone. On the paper case the
#: last two meshes keep 74 % and 99 % (11 and 1 IPOPT iterations instead of 21 and 19); the
#: first two keep 0 and 10 %, where the transferred multipliers cost iterations (34 and 29
#: instead of 16 and 19). None: always the primal point.
PRIMAL_DUAL_SHARE = 0.5
#: ``SolverOptions.path_screening`` of the refined meshes: path inequalities whose slack at
#: the last mesh's solution exceeds this share of their bound are left out of the NLP and
#: checked after the solve (:mod:`flexmotion.ocp.screening`). None: every row. On the paper
#: case the refined NLPs keep 3 % of their 21 inequality rows per point (8671 of 16 422 rows
#: at 391 points, 8528 with a margin of 0.1, 8470 with 0.03), same meshes and t_f to 2e-9.
PATH_SCREENING: float | None = 0.3
#: Re-centrings of the free final-time box when t_f ends on its lower end (within RTOL).
TIME_BOX_ROUNDS = 4
TIME_BOX_RTOL = 1e-6
#: Refined-mesh Solvers a Planner keeps (least recently used dropped first): one plan's
#: refinement (four on the paper case) and its back-off re-solves on the last of them.
REFINED_SOLVERS = 4
#: IPOPT iterations between two progress lines.
PROGRESS_EVERY = 10
#: Controller rate of the exported table the verification checks, unless the Planner is
#: given the configuration's ``output.rate_hz``.
DEFAULT_RATE_HZ = 1000.0
Progress = Callable[[str], None]


def _quiet(message: str) -> None:
    """Progress sink that drops everything."""


@dataclass(eq=False)
class PlanRun:
    """The state of one :meth:`Planner.plan` call, passed from step to step.

    Attributes
    ----------
    move, limits : Move, Limits
        What is planned, against the user's limits.
    quintic : QuinticGuess
        The guess (its duration also centres the final-time box).
    problem : flexmotion.ocp.Problem
        The current problem (the time box and the back-off change its bounds).
    solution : flexmotion.ocp.Solution or None
        The current solution.
    progress : callable
        The progress sink.
    history : list of dict
        One row per NLP solve.
    timings : dict of str to float
        Seconds spent per step (``build``, ``solve``, ``verify``, ``backoff``, ``total``).
    factors : dict of str to float
        Back-off factors on the NLP's bounds (empty: the user's limits).
    refinement : str
        Why refinement stopped.
    verification : Verification or None
    t_f_at_limits : float
        t_f before any back-off.
    note : str
        Why the back-off stopped, when it could not help.
    """

    move: Move
    limits: object
    quintic: QuinticGuess
    problem: object
    progress: Progress = _quiet
    solution: object = None
    history: list = field(default_factory=list)
    timings: dict = field(default_factory=lambda: {"build": 0.0, "solve": 0.0})
    factors: dict = field(default_factory=dict)
    refinement: str = "not requested"
    verification: Verification | None = None
    t_f_at_limits: float = math.nan
    note: str = ""

    @property
    def duration(self) -> float:
        """The duration the final-time box is built around (s)."""
        box = self.problem.final_time
        return float(box.guess) if isinstance(box, ocp.FreeTime) else self.quintic.duration


class Planner:
    """Point-to-point planning for one robot, objective, mesh and solver set-up.

    Parameters
    ----------
    params : RobotParameters
    limits : Limits
        The default limits; :meth:`plan` may take others with the same ``gamma0``.
    modes : int
        Flexible coordinates per link.
    objective : ObjectiveOptions, optional
    mesh : MeshOptions, optional
    solver : SolverOptions, optional
    formulation : {"inverse", "implicit"}
        See :class:`~flexmotion.planning.problem.PointToPoint`.
    rigid : bool
        Plan for the rigid robot (no flexibility limits): the lower bound of t_f.
    expand : bool
        Build the NLP in SX (faster to evaluate) rather than MX.
    rate_hz : float
        Controller rate of the exported table that the verification checks.
    singularity_bound : float
        Lower bound of the singularity measure along the whole move (0 switches it off).
    cpu_budget : float
        CPU seconds one move may take (:data:`MOVE_CPU_BUDGET`; ``math.inf``: no limit).
    """

    def __init__(self, params, limits, *, modes: int = 1,
                 objective: ObjectiveOptions | None = None,
                 mesh: MeshOptions | None = None, solver: SolverOptions | None = None,
                 formulation: str = "inverse", rigid: bool = False,
                 expand: bool = True, rate_hz: float = DEFAULT_RATE_HZ,
                 singularity_bound: float = PATH_SINGULARITY_BOUND,
                 foreshortening: bool = False,
                 cpu_budget: float = MOVE_CPU_BUDGET) -> None:
        from flexmotion.robots import Robot3RRR

        start = time.perf_counter()
        self.params, self.limits = params, limits
        self.objective = ObjectiveOptions() if objective is None else objective
        self.mesh_options = MeshOptions() if mesh is None else mesh
        self.solver_options = SolverOptions() if solver is None else solver
        check_ordered(dict(self.solver_options.ipopt))  # the API's options too, before a build
        self.expand = expand
        self.rate_hz = float(rate_hz)
        self.singularity_bound = float(singularity_bound)
        if not (isinstance(cpu_budget, int | float) and cpu_budget > 0):
            raise ConfigError(f"`cpu_budget` must be a number of seconds > 0 (math.inf: no "
                              f"limit), got {cpu_budget!r}")
        self.cpu_budget = float(cpu_budget)
        self.rigid_robot = Robot3RRR(params, rigid=True)
        self.robot = (self.rigid_robot if rigid else
                      Robot3RRR(params, modes=modes, foreshortening=foreshortening))
        # Poses are checked on a flexible model (at m = 0 the same closure as the rigid one):
        # the rigid model's check_pose cannot handle zero flexible coordinates at present.
        self._pose_robot = Robot3RRR(params, modes=1) if rigid else self.robot
        self.problem_builder = PointToPoint(self.robot, limits, self.objective,
                                            formulation=formulation)
        self.start_mesh = ocp.Mesh.uniform(self.mesh_options.intervals,
                                           self.mesh_options.degree)
        # Refined meshes differ from move to move: keep the starting mesh's Solver and only
        # the REFINED_SOLVERS most recently used refined ones (each holds its NLP and IPOPT's
        # workspace, 50–80 MB at ~500 points: four refined moves grew a Planner to 1.2 GB).
        self.pool = ocp.SolverPool(size=REFINED_SOLVERS, pinned=(self.start_mesh,))
        self._rigid: Planner | None = None
        self.model_time = time.perf_counter() - start

    # ------------------------------------------------------------------ checks
    def check_move(self, move: Move) -> None:
        """Raise WorkspaceError/SingularityError if the start, goal or line between fails."""
        robot = self._pose_robot
        for name, pose in (("start", move.start), ("goal", move.goal)):
            try:
                robot.check_pose(np.asarray(pose))
            except ModelError as exc:
                raise type(exc)(f"move {name} {_mm(pose)}: {exc}") from None
        fractions = np.linspace(0.0, 1.0, LINE_CHECKS)
        line = (np.asarray(move.start)[:, None]
                + (np.asarray(move.goal) - np.asarray(move.start))[:, None] * fractions)
        try:
            robot.check_pose(line)
        except ModelError as exc:
            raise type(exc)(
                f"the straight line from start {_mm(move.start)} to goal {_mm(move.goal)} "
                f"(the initial guess) leaves the usable workspace: {exc}"
            ) from None
        check_line_crossings(robot, move)  # a singularity crossed between the samples

    # ------------------------------------------------------------------ solving
    def nlp_options(self, mesh: ocp.Mesh) -> ocp.SolverOptions:
        """The NLP options of ``mesh``: the starting mesh's, or the refined meshes'.

        Meshes other than the starting one (refinement) get at most
        ``REFINED_MAX_ITERATIONS`` IPOPT iterations: on this problem a refined NLP can creep
        for thousands of iterations (see docs/planning.md), and the refinement then keeps the
        last converged solution.
        """
        options = self.solver_options
        iterations, refined, screening = options.max_iterations, {}, None
        if mesh != self.start_mesh:
            iterations, refined = min(iterations, REFINED_MAX_ITERATIONS), REFINED_IPOPT
            screening = PATH_SCREENING
        # With refinement ahead, the starting mesh (too small to be worth compiling) starts
        # compiling the per-point derivatives in the background for the refined meshes.
        return ocp.SolverOptions(
            expand=self.expand, tolerance=options.tolerance, max_iterations=iterations,
            verbose=self._verbose, callback=self._on_iteration,
            ipopt_options={**PLANNER_IPOPT, **refined, **dict(options.ipopt)},
            compile_derivatives="prefetch" if self.mesh_options.refine else "auto",
            path_screening=screening)

    def solver(self, mesh: ocp.Mesh, problem, guess) -> tuple[ocp.Solver, float]:
        """The Solver for ``mesh`` from the pool, built on first use; and its build time (s)."""
        return self.pool.get(problem, mesh, self.nlp_options(mesh), guess=guess)

    _verbose = False
    _progress: Progress = staticmethod(_quiet)
    _dynamics_error: DynamicsError | None = None
    _deadline: Deadline = Deadline()

    def _on_iteration(self, status) -> bool:
        """IPOPT iteration callback: every ``PROGRESS_EVERY``-th iteration to the sink; True
        (stop the solve) once the move's CPU budget has run out."""
        if status.iteration % PROGRESS_EVERY == 0 and status.iteration:
            self._progress(f"  IPOPT iteration {status.iteration:4d}: objective "
                           f"{status.objective:.6g}, constraint violation "
                           f"{status.constraint_violation:.1e}")
        return self._deadline.passed()

    def deadline(self, *, wall: float = math.inf) -> Deadline:
        """The deadline of a move started now: ``cpu_budget`` of CPU, ``wall`` seconds."""
        return Deadline(cpu=time.process_time() + self.cpu_budget,
                        wall=time.monotonic() + wall)

    def problem(self, run: PlanRun, *, duration: float | None = None):
        """The problem of ``run``'s move at its back-off factors (box around ``duration``)."""
        return self.problem_builder.problem(
            run.move, run.limits, duration=run.duration if duration is None else duration,
            factors=run.factors, singularity_bound=self.singularity_bound)

    def plan(self, move: Move, *, limits=None, duration: float | None = None,
             guess=None, refine: bool | None = None, verify: bool = True,
             progress: Progress | None = None,
             deadline: Deadline | None = None) -> PlanResult:
        """Plan one move: guess → time box → refine → verify → back-off.

        Parameters
        ----------
        move : Move
        limits : Limits, optional
            Bounds for this move (default: the Planner's); same ``gamma0``.
        duration : float, optional
            Duration of the quintic guess (s); default from the limits.
        guess : flexmotion.ocp.Guess or Solution, optional
            Start the first NLP from this instead of the quintic (a warm start, e.g. a
            neighbouring move's solution); the quintic still sets the final-time box.
        refine : bool, optional
            Refine the mesh to ``mesh.tolerance`` (default ``mesh.refine``).
        verify : bool
            Run the verification (and the back-off it may call for).
        progress : callable, optional
            Receives one line per step.
        deadline : Deadline, optional
            When IPOPT is stopped (default :meth:`deadline`: ``cpu_budget`` from now;
            :func:`~flexmotion.planning.retries.plan_with_retries` and the batch's plan job
            give one deadline to all the plans of a move). A stopped solve ends like a
            failed one: on the starting mesh the plan fails; during refinement the last
            converged mesh is kept and verified, no back-off follows, and the diagnosis says
            the budget ran out.

        Raises
        ------
        WorkspaceError, SingularityError
            The start, the goal or the line between them is not usable.
        """
        started = time.perf_counter()
        run = self._start(move, self.limits if limits is None else limits, duration,
                          _quiet if progress is None else progress)
        if deadline is not None and not isinstance(deadline, Deadline):
            raise ConfigError(f"`deadline` must be a Deadline, got {deadline!r}")
        self._deadline = self.deadline() if deadline is None else deadline
        try:
            self._solve(run, self.start_mesh, run.problem,
                        self._first_guess(run) if guess is None else guess)
            self._fit_time_box(run)
            if ((self.mesh_options.refine if refine is None else refine)
                    and run.solution.success):
                self._refine(run)
            run.t_f_at_limits = float(run.solution.final_time)
            if verify and run.solution.success:
                self._verify_and_back_off(run)
            run.timings["total"] = time.perf_counter() - started
            return self._result(run)
        finally:  # solves outside a plan (diagnoses) are not stopped by its budget
            self._deadline = Deadline()

    # ------------------------------------------------------------------ the steps
    def _start(self, move, limits, duration, progress) -> PlanRun:
        """Check the move and make its guess and first problem."""
        self._progress = progress
        self.check_move(move)
        quintic = quintic_guess(self.robot, self.rigid_robot, move, limits, duration=duration)
        box = quintic.duration
        if self.objective.fixed_time:
            quintic = quintic_guess(self.robot, self.rigid_robot, move, limits,
                                    duration=self.objective.duration)
            progress(f"guess: quintic of the fixed duration {quintic.duration * 1e3:.2f} ms")
        else:
            progress(f"guess: quintic of {quintic.duration * 1e3:.2f} ms (limited by "
                     f"{max(quintic.limiting, key=quintic.limiting.get)})")
        run = PlanRun(move=move, limits=limits, quintic=quintic, problem=None,
                      progress=progress)
        run.problem = self.problem(run, duration=box)
        return run

    def _first_guess(self, run: PlanRun):
        return self.problem_builder.guess(run.quintic, run.limits)

    def _solve(self, run: PlanRun, mesh, problem, guess, *, kind: str = "mesh",
               multipliers: bool = False):
        """One NLP solve on ``mesh``, recorded in ``run``; returns the solution."""
        solver, build = self.solver(mesh, problem, guess)
        solution = solver.solve(problem, guess=guess, multipliers=multipliers)
        self._record(run, mesh, kind=kind, iterations=solution.iterations,
                     solve_time=solution.solve_time, build=build, status=solution.status,
                     final_time=float(solution.final_time))
        if run.solution is None:
            run.solution = solution
        return solution

    def _record(self, run: PlanRun, mesh, *, kind, iterations, solve_time, build, status,
                final_time) -> None:
        """One history row, timings and a progress line for an NLP solve."""
        if build:
            run.progress(f"built NLP for {mesh.n_intervals} intervals / {mesh.n_points} "
                         f"points in {build:.2f} s")
        run.timings["build"] += build
        run.timings["solve"] += solve_time
        run.history.append({"intervals": mesh.n_intervals, "points": mesh.n_points,
                            "iterations": iterations, "solve_time_s": solve_time,
                            "build_time_s": build, "status": status, "t_f_s": final_time,
                            "max_error": None, "kind": kind})
        run.progress(f"{kind} solve {len(run.history) - 1}: {mesh.n_intervals} intervals / "
                     f"{mesh.n_points} points, {iterations} IPOPT iterations, "
                     f"{solve_time:.2f} s, t_f = {final_time * 1e3:.4f} ms ({status})")

    def _fit_time_box(self, run: PlanRun) -> None:
        """Re-solve while t_f sits on the lower end of the free final-time box.

        The box is [0.1, 10] × the quintic estimate; when a limit is very tight the quintic
        (quasi-static Δη ∝ 1/T²) overestimates the duration more than tenfold and the
        optimum is clipped by the box: with Δy ≤ 1 µm the first solve stops at the box's
        78.2 ms, while the move needs 66.1 ms. Each round re-centres the box on the last
        t_f and re-solves warm (only bounds change); a round that fails keeps the converged
        (clipped) solution, which the summary shows.
        """
        for _ in range(TIME_BOX_ROUNDS):
            box, solution = run.problem.final_time, run.solution
            if not (solution.success and isinstance(box, ocp.FreeTime)
                    and solution.final_time <= box.lower * (1.0 + TIME_BOX_RTOL)):
                return
            run.progress(f"t_f = {solution.final_time * 1e3:.4f} ms is at the lower end of "
                         "the final-time box: re-centring the box on it")
            wider = self.problem(run, duration=float(solution.final_time))
            attempt = self._solve(run, solution.mesh, wider, solution, kind="time-box")
            if not attempt.success:
                return
            run.problem, run.solution = wider, attempt

    def _refine(self, run: PlanRun) -> None:
        """hp-refine the mesh until the robot's dynamics and its limits hold between nodes.

        ocp's refinement pipeline (:class:`flexmotion.ocp.RefinementPipeline`, the
        Patterson–Hager–Rao ph rule) with the robot's error estimate as its plug-in: the
        error of the equations of motion between the nodes against ``mesh.tolerance`` and
        the limits' overshoot between nodes against ``mesh.path_tolerance``
        (:meth:`~flexmotion.planning.accuracy.DynamicsError.estimate`). Each NLP is
        warm-started from the last, on Solvers from the Planner's pool.
        """
        options = self.mesh_options
        if self._dynamics_error is None:
            self._dynamics_error = DynamicsError(self.problem_builder)
        pipeline = ocp.RefinementPipeline(
            refinement=ocp.Refinement(
                tolerance=options.tolerance, max_iterations=options.max_iterations,
                min_degree=REFINED_DEGREES[0], max_degree=REFINED_DEGREES[1],
                margin=REFINE_MARGIN, primal_dual_share=PRIMAL_DUAL_SHARE, switches=False),
            options=self.nlp_options(self.start_mesh),
            refined_options=self.nlp_options(_REFINED),
            estimate=self._dynamics_error.estimate(run.move, run.limits,
                                                   path_tolerance=options.path_tolerance),
            pool=self.pool,
            on_step=lambda step: self._record_mesh(run, step),
        )
        refined = pipeline.refine(run.problem, run.solution)
        remaining = options.max_iterations
        for _ in range(RESCUES):
            remaining -= len(refined.refinement.iterations) - 1  # the meshes solved
            rescued = self._rescue(run, refined)
            if rescued is None:
                break
            # Refinement goes on from the rescued mesh, within the plan's mesh iterations.
            pipeline.refinement = dataclasses.replace(pipeline.refinement,
                                                      max_iterations=max(remaining, 0))
            refined = pipeline.refine(run.problem, rescued)
        run.solution, run.refinement = refined, str(refined.refinement.reason)
        if self.out_of_budget():
            run.note = self.budget_note(run)

    def _rescue(self, run: PlanRun, refined):
        """A refined mesh whose NLP failed, solved again from the kept solution's primal-dual
        point; None when there is nothing to rescue or the rescue fails too.

        ocp's pipeline starts a refined mesh from the previous solution's primal point unless
        the meshes share ``PRIMAL_DUAL_SHARE`` of their intervals; when that NLP fails it
        keeps the previous (coarser) solution, which is then too coarse to verify. The
        primal-dual start (:mod:`flexmotion.ocp.transfer`) keeps IPOPT near the previous
        optimum where the primal start, at IPOPT's default barrier parameter, can wander
        off to another local minimum (see ``REFINED_MAX_ITERATIONS``). If that fails too,
        the kept mesh with its intervals halved is solved from the kept primal point (a
        smaller step). Not tried when the pipeline already tried the primal-dual start, or
        the budget is spent.
        """
        history = refined.refinement
        failed = history.iterations[-1]
        if (history.reason != ocp.StopReason.NLP_FAILURE or failed.iteration == 0
                or self.out_of_budget()
                or shared_fraction(refined.mesh, failed.mesh) >= PRIMAL_DUAL_SHARE):
            return None
        run.progress(f"rescue: the {failed.mesh.n_points}-point mesh failed "
                     f"({failed.status}); solving it again from the "
                     f"{refined.mesh.n_points}-point solution's primal-dual point")
        solution = self._solve(run, failed.mesh, run.problem, refined, kind="rescue",
                               multipliers=True)
        if solution.success or self.out_of_budget():
            return solution if solution.success else None
        # A smaller step: every interval of the kept mesh halved, from its primal point.
        halved = refined.mesh.halved()
        run.progress(f"rescue: that failed too ({solution.status}); stepping back to the "
                     f"kept mesh with its intervals halved ({halved.n_points} points)")
        solution = self._solve(run, halved, run.problem, refined, kind="rescue, halved")
        return solution if solution.success else None

    def _record_mesh(self, run: PlanRun, step) -> None:
        """The pipeline's hook: one history row per NLP solve, the mesh's errors on the last."""
        for record in step.solves:
            kind = "mesh, primal-dual start" if record.start == "primal-dual" else "mesh"
            self._record(run, record.mesh, kind=kind, iterations=record.iterations,
                         solve_time=record.solve_time, build=record.build_time,
                         status=record.status, final_time=record.final_time)
        if step.errors is None:
            return
        errors, tolerance = step.errors.details, self.mesh_options
        run.history[-1]["max_error"] = float(np.max(errors.collocation))
        run.history[-1]["max_path_excess"] = float(np.max(errors.path))
        run.progress(f"mesh {len(run.history) - 1}: dynamics error "
                     f"{np.max(errors.collocation):.2e} (tolerance {tolerance.tolerance:g}), "
                     f"limit overshoot {np.max(errors.path):.2e} (tolerance "
                     f"{tolerance.path_tolerance:g})")

    def _verify(self, run: PlanRun, solution) -> Verification:
        """The verification of ``solution`` against the user's limits."""
        from flexmotion.planning.run import trajectory_table

        exported = trajectory_table(self._result(run, solution=solution, verification=None),
                                    rate_hz=self.rate_hz)
        return verify_plan(self.robot, run.limits, solution, run.move.goal, table=exported,
                           rate_hz=self.rate_hz, singularity_bound=self.singularity_bound)

    def _verify_and_back_off(self, run: PlanRun) -> None:
        """Verify; while a limit is exceeded between nodes, tighten its bound and re-solve.

        Stops at the first plan that passes, else keeps the last one with why the back-off
        stopped (:mod:`flexmotion.planning.backoff`).
        """
        started = time.perf_counter()
        run.verification = self._verify(run, run.solution)
        verify_time = time.perf_counter() - started
        best = (run.solution, run.verification, {}) if run.verification.passed else None
        for _ in range(backoff.ROUNDS):
            if run.verification.passed:
                # The first verified plan ends the back-off: later rounds (tighten a limit
                # 0.05–0.1 % over, relax one as slack) moved t_f by ~1e-5 relative for a
                # re-solve of 20–26 IPOPT iterations on the ~1000-point mesh each.
                break
            if self.out_of_budget():
                run.note = self.budget_note(run)
                break
            step = backoff.next_factors(run.factors, run.verification)
            if step.factors is None:
                run.note = step.stop
                break
            run.factors = step.factors
            run.progress("back-off: " + ", ".join(f"{n} bound × {f:.4f}"
                                                  for n, f in run.factors.items()))
            run.problem = self.problem(run)
            new = self._solve(run, run.solution.mesh, run.problem, run.solution,
                              kind="back-off")
            if not new.success:
                run.note = f"back-off stopped: the re-solve did not converge ({new.status})"
                break
            run.solution = new
            verified = time.perf_counter()
            run.verification = self._verify(run, new)
            verify_time += time.perf_counter() - verified
            if run.verification.passed and (best is None or new.final_time
                                            < best[0].final_time):
                best = (new, run.verification, dict(run.factors))
        else:
            if not run.verification.passed:
                run.note = (f"back-off did not settle in {backoff.ROUNDS} re-solves "
                            "(factors " + ", ".join(f"{n} × {f:.4f}"
                                                    for n, f in run.factors.items()) + ")")
        if best is not None:
            run.solution, run.verification, run.factors = best
            run.note = ""
        run.timings["verify"] = verify_time
        run.timings["backoff"] = time.perf_counter() - started - verify_time

    def out_of_budget(self) -> bool:
        """Whether the budget of the plan in progress has run out (one deadline per plan)."""
        return self._deadline.passed()

    def budget_note(self, run: PlanRun) -> str:
        """One phrase: which budget ran out, and where."""
        last = run.history[-1] if run.history else {"points": 0}
        return (f"the move's {self._deadline.what_ran_out(self.cpu_budget)} ran out on the "
                f"{last['points']}-point mesh")

    def _result(self, run: PlanRun, *, solution=None, verification=...) -> PlanResult:
        """The PlanResult of ``run`` (or of another ``solution`` of it)."""
        solution = run.solution if solution is None else solution
        verification = run.verification if verification is ... else verification
        active = []
        if verification is not None:  # active at the bounds the NLP was given
            active = active_constraints(self.robot, run.limits, solution, factors=run.factors)
        result = PlanResult(
            move=run.move, limits=run.limits, objective=self.objective, solution=solution,
            robot=self.robot, status=solution.status, nlp_success=bool(solution.success),
            verification=verification, active=active, mesh_history=run.history,
            timings=run.timings,
            guess={"duration_s": run.quintic.duration,
                   "limiting_durations_s": run.quintic.limiting},
            refinement=run.refinement, backoff=dict(run.factors),
            t_f_at_limits=run.t_f_at_limits,
        )
        if not solution.success:  # name the violated constraints and the limits to relax
            from flexmotion.planning.violations import explain_failure

            if self.out_of_budget():
                return dataclasses.replace(result, diagnosis=f"stopped: {self.budget_note(run)}")
            return dataclasses.replace(result, diagnosis=explain_failure(self, result))
        if verification is not None and not verification.passed:
            reasons = "; ".join(verification.failures())
            note = f"; {run.note}" if run.note else ""
            return dataclasses.replace(result,
                                       diagnosis=f"verification failed: {reasons}{note}")
        return result

    def rigid_lower_bound(self, move: Move, *, limits=None) -> PlanResult:
        """The same move on the rigid robot: same torque, torque-rate and speed limits, no
        flexibility limits, on the starting mesh without refinement.

        Flexibility only adds constraints (and dynamics that must come to rest), so its t_f
        is a lower bound of the flexible robot's (solved as the pure minimum-time problem,
        without the torque-rate regularisation ``objective.smoothing``).
        """
        limits = self.limits if limits is None else limits
        if self._rigid is None:  # built on first use, kept with its Solvers
            mesh = MeshOptions(intervals=self.mesh_options.intervals,
                               degree=self.mesh_options.degree, refine=False)
            objective = self.objective
            if objective.kind == "minimum_time":  # the pure minimum time: no regularisation
                objective = dataclasses.replace(objective, smoothing=0.0)
            self._rigid = Planner(self.params, limits, objective=objective, mesh=mesh,
                                  solver=self.solver_options, rigid=True,
                                  singularity_bound=self.singularity_bound)
        return self._rigid.plan(move, limits=limits, verify=False)


def _mm(pose) -> str:
    return f"({1e3 * pose[0]:.3f} mm, {1e3 * pose[1]:.3f} mm, {math.degrees(pose[2]):.3f}°)"


#: A mesh that is not the starting one: what :meth:`Planner.nlp_options` gives refined meshes.
_REFINED = ocp.Mesh.uniform(1, 1)


def planner_for(params, limits, *, modes: int = 1, objective: ObjectiveOptions | None = None,
                mesh: MeshOptions | None = None, solver: SolverOptions | None = None,
                rigid: bool = False, verbose: bool = False,
                rate_hz: float = DEFAULT_RATE_HZ,
                singularity_bound: float = PATH_SINGULARITY_BOUND,
                foreshortening: bool = False) -> Planner:
    """A :class:`Planner` for these pieces (keyword-only), with IPOPT's log if ``verbose``.

    Built Solvers live in the Planner's pool: a caller that plans many moves, sweep points or
    retries keeps the Planner and passes each move's ``limits`` to :meth:`Planner.plan`.
    """
    planner = Planner(params, limits, modes=modes, objective=objective, mesh=mesh,
                      solver=solver, rigid=rigid, rate_hz=rate_hz,
                      singularity_bound=singularity_bound, foreshortening=foreshortening)
    planner._verbose = verbose
    return planner
