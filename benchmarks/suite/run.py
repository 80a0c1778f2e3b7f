"""Run the published-problem suite: fixed meshes, refinement, and the plain-CasADi floor.

For every problem of :mod:`benchmarks.suite.catalog`: one ``solve_adaptive`` from the
default starting mesh with default options ("refined"); then, on the mesh it ended on as a
fixed mesh, one cold solve from the same guess ("fixed") and the plain-CasADi floor
(:mod:`benchmarks.peers.floor_ocp`) where it can read the problem (explicit dynamics, no
static parameters, no boundary constraints) ("floor"); and the floor once more, cold, on
every mesh the refinement solved ("floor_refined": the same meshes as the refined row, the
floor's time for that sequence). Each row gives the
objective error against the published optimum, the t_f error where one is published, NLPs,
points, IPOPT iterations, CPU seconds (process) and wall seconds.
"""

from __future__ import annotations

import math
import resource
import time
from dataclasses import dataclass

import numpy as np

from benchmarks.suite.catalog import PROBLEMS, SuiteProblem
from flexmotion import ocp

__all__ = ["Row", "fixed_row", "floor_row", "refined_row", "run_problem"]


def cpu_seconds() -> float:
    """User + system CPU time of this process and its finished children."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


@dataclass(frozen=True)
class Row:
    """One solve of one problem."""

    problem: str
    mode: str  # "fixed", "refined", "floor" or "floor_refined"
    objective: float
    error: float  # |J - J*|
    within: bool  # error <= half a unit of the last published digit
    final_time_error: float
    nlps: int
    points: int
    iterations: int
    cpu: float
    wall: float
    status: str  # IPOPT status (fixed, floor) or refinement stop reason
    message: str = ""

    @property
    def relative_error(self) -> float:
        return self.error / max(abs(self.objective - self.error), 1e-300)


def _timed(function):
    cpu, wall = cpu_seconds(), time.perf_counter()
    out = function()
    return out, cpu_seconds() - cpu, time.perf_counter() - wall


def _tf_error(spec: SuiteProblem, solution) -> float:
    if spec.final_time_reference is None:
        return math.nan
    return abs(float(solution.final_time) - spec.final_time_reference)


def within(spec: SuiteProblem, error: float) -> bool:
    """Within the published digits, or within the default mesh tolerance (relative) where
    more digits are published than a 1e-6 mesh can promise."""
    return error <= max(spec.tolerance, MESH_ACCURACY * abs(spec.reference))


MESH_ACCURACY = 1e-6  # the default Refinement.tolerance


def fixed_row(spec: SuiteProblem, options: ocp.SolverOptions | None = None,
              mesh: ocp.Mesh | None = None) -> Row:
    """One cold solve on a fixed mesh (default the problem's uniform ``spec.mesh``)."""
    problem = spec.build()
    if mesh is None:
        mesh = ocp.Mesh.uniform(intervals=spec.mesh[0], degree=spec.mesh[1])
    guess = spec.initial_guess(problem)

    def run():
        return ocp.Solver(problem, mesh, guess=guess, options=options).solve()

    solution, cpu, wall = _timed(run)
    error = abs(solution.objective - spec.reference)
    return Row(spec.name, "fixed", solution.objective, error,
               bool(solution.success and within(spec, error)), _tf_error(spec, solution), 1,
               mesh.n_points, solution.iterations, cpu, wall, solution.status)


def refined_row(spec: SuiteProblem, refinement: ocp.Refinement | None = None,
                options: ocp.SolverOptions | None = None,
                mesh: ocp.Mesh | None = None) -> tuple[Row, ocp.Mesh]:
    """``solve_adaptive`` from the default starting mesh (or ``mesh``); the row and the mesh
    it ended on."""
    row, final, _ = _refined_with_meshes(spec, refinement, options, mesh)
    return row, final


def _refined_with_meshes(spec, refinement=None, options=None, mesh=None):
    """The refined row, the mesh it ended on, and every mesh it solved."""
    problem = spec.build()
    guess = spec.initial_guess(problem)

    def run():
        return ocp.solve_adaptive(problem, mesh, refinement=refinement, guess=guess,
                                  options=options)

    solution, cpu, wall = _timed(run)
    history = solution.refinement
    error = abs(solution.objective - spec.reference)
    row = Row(spec.name, "refined", solution.objective, error,
              bool(history.converged and within(spec, error)), _tf_error(spec, solution),
              len(history.iterations), solution.mesh.n_points,
              sum(r.nlp_iterations for r in history.iterations), cpu, wall,
              str(history.reason), history.message)
    return row, solution.mesh, [it.mesh for it in history.iterations]


def floor_readable(problem: ocp.Problem) -> bool:
    """Whether the plain-CasADi floor transcribes this problem."""
    return (isinstance(problem.dynamics, ocp.Explicit) and not problem.n_p
            and not problem.boundary_constraints
            and isinstance(problem.initial_time, ocp.FixedTime))


def floor_row(spec: SuiteProblem, mesh: ocp.Mesh | None = None) -> Row | None:
    """The plain-CasADi floor on a fixed mesh (default ``spec.mesh``; None where it cannot
    read the problem)."""
    from benchmarks.peers import floor_ocp

    problem = spec.build()
    if not floor_readable(problem):
        return None
    guess = spec.initial_guess(problem)

    if mesh is None:
        mesh = ocp.Mesh.uniform(intervals=spec.mesh[0], degree=spec.mesh[1])

    def run():
        return floor_ocp.run_ocp(problem, guess, intervals=0, degree=0, label=spec.name,
                                 fractions=mesh.fractions, degrees=mesh.degrees)

    result, cpu, wall = _timed(run)
    error = abs(result.objective - spec.reference)
    return Row(spec.name, "floor", result.objective, error,
               bool(result.success and within(spec, error)), math.nan, 1,
               mesh.n_points, result.iterations, cpu, wall,
               "Solve_Succeeded" if result.success else "failed")


def floor_sequence_row(spec: SuiteProblem, meshes: list[ocp.Mesh]) -> Row | None:
    """The plain-CasADi floor solved cold on each of ``meshes`` in turn (the meshes a
    refinement solved): CPU, wall and iterations summed, the objective of the last."""
    rows = [floor_row(spec, mesh) for mesh in meshes]
    if not rows or rows[0] is None:
        return None
    last = rows[-1]
    succeeded = all(r.status == "Solve_Succeeded" for r in rows)
    return Row(spec.name, "floor_refined", last.objective, last.error,
               bool(last.within and succeeded), math.nan, len(rows), last.points,
               sum(r.iterations for r in rows), sum(r.cpu for r in rows),
               sum(r.wall for r in rows), "Solve_Succeeded" if succeeded else "failed")


def run_problem(spec: SuiteProblem, *, modes=("fixed", "refined", "floor", "floor_refined"),
                refinement=None, options=None) -> list[Row]:
    """Refined from the default mesh, then fixed and floor on the mesh it ended on (on the
    problem's uniform ``spec.mesh`` without the refined mode), and the floor on every mesh
    the refinement solved."""
    rows, mesh, meshes = [], None, []
    if "refined" in modes:
        row, mesh, meshes = _refined_with_meshes(spec, refinement, options)
        rows.append(row)
    if "fixed" in modes:
        rows.append(fixed_row(spec, options, mesh))
    if "floor" in modes:
        row = floor_row(spec, mesh)
        if row is not None:
            rows.append(row)
    if "floor_refined" in modes and meshes:
        row = floor_sequence_row(spec, meshes)
        if row is not None:
            rows.append(row)
    return rows


def format_rows(rows: list[Row]) -> str:
    """A Markdown table of the rows."""
    lines = ["| problem | mode | objective | |J − J*| | ok | NLPs | points | IPOPT it | CPU s | "
             "wall s | stop |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r.problem} | {r.mode} | {r.objective:.10g} | {r.error:.1e} | "
            f"{'yes' if r.within else 'NO'} | {r.nlps} | {r.points} | {r.iterations} | "
            f"{r.cpu:.2f} | {r.wall:.2f} | {r.status} |")
    return "\n".join(lines)


def totals(rows: list[Row]) -> dict:
    """CPU and wall totals per mode, and the fixed-mesh totals on the floor's problems."""
    out = {}
    for mode in ("fixed", "refined", "floor", "floor_refined"):
        chosen = [r for r in rows if r.mode == mode]
        out[mode] = (sum(r.cpu for r in chosen), sum(r.wall for r in chosen), len(chosen))
    floor_names = {r.problem for r in rows if r.mode == "floor"}
    for mode in ("fixed", "refined"):
        same = [r for r in rows if r.mode == mode and r.problem in floor_names]
        out[f"{mode}_on_floor_problems"] = (sum(r.cpu for r in same),
                                            sum(r.wall for r in same), len(same))
    return out


def all_problems(names=None) -> list[SuiteProblem]:
    if not names:
        return list(PROBLEMS)
    chosen = [p for p in PROBLEMS if p.name in set(names)]
    if len(chosen) != len(set(names)):
        known = [p.name for p in PROBLEMS]
        raise SystemExit(f"unknown problem(s) {sorted(set(names) - set(known))}; known: {known}")
    return chosen


np.seterr(all="ignore")


def format_totals(total: dict) -> str:
    """The totals as a Markdown table."""
    lines = ["| solves | problems | CPU s | wall s |", "|---|---|---|---|"]
    names = {"refined": "flexmotion, refinement from the default mesh",
             "refined_on_floor_problems": "flexmotion, refinement, the floor's problems",
             "floor_refined": "plain-CasADi floor, cold on every mesh the refinement solved",
             "fixed": "flexmotion, fixed (final) meshes, cold",
             "fixed_on_floor_problems": "flexmotion, fixed meshes, the floor's problems",
             "floor": "plain-CasADi floor, the same fixed meshes"}
    for key, label in names.items():
        cpu, wall, count = total.get(key, (0.0, 0.0, 0))
        lines.append(f"| {label} | {count} | {cpu:.1f} | {wall:.1f} |")
    return "\n".join(lines)
