"""Build and solve times of the paper's move, and where the time goes.

Run with ``OPENBLAS_NUM_THREADS=1 python benchmarks/planner.py`` (``--refine`` adds the refined
run, ``--baseline`` the refined run again with every refined mesh started from the primal
point alone (the planner before its primal-dual start), ``--no-screening`` the refined run
first with every path row on the refined meshes (the planner before path-row screening; the
table's last column gives each NLP's rows and those its screen kept), ``--fresh-cache`` an
empty compiled-derivative cache (the first run on a machine), ``--implicit`` the implicit-dynamics
formulation for comparison, ``--moves`` the next-move times on moves across the workspace,
``--plan`` the stages of ``flexmotion plan examples/paper_case.toml``: planning with its
cross-check, Figure 4, the comparison with the baselines, its figures, the GIF). The process
keeps freed memory as the ``flexmotion`` command's does (:mod:`flexmotion.allocator`);
``--default-allocator`` leaves glibc's default. Prints tables; wall and CPU (process and
children) time are both given because the machine is shared: CPU time is the cost, wall time
what a user waits.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from flexmotion.allocator import keep_freed_memory  # noqa: E402
from flexmotion.planning import MeshOptions, Move, Planner  # noqa: E402
from flexmotion.planning import planner as planner_module  # noqa: E402
from flexmotion.robots import reference_parameters  # noqa: E402

Y0 = 0.1875 / math.sqrt(3)
PAPER_MOVE = Move(start=(0.1875, Y0, 0.0), goal=(0.2175, Y0, 0.0))
#: Further moves for the next-move times (m, m, rad).
OTHER_MOVES = (
    Move(start=(0.1875, Y0, 0.0), goal=(0.1575, Y0, 0.0)),
    Move(start=(0.1875, Y0, 0.0), goal=(0.1875, Y0 + 0.03, 0.0)),
    Move(start=(0.17, 0.10, 0.0), goal=(0.20, 0.12, 0.0)),
)


def _built(planner: Planner, mesh):
    """The Planner's built Solver of ``mesh`` (the benchmark may look inside its pool)."""
    return next(solver for key, solver in planner.pool._solvers.items() if key[1] == mesh)


def _rows(planner: Planner, history: dict) -> str:
    """The constraint rows of a history row's NLP, and those its screen kept."""
    for solver in planner.pool._solvers.values():
        if solver.mesh.n_points == history["points"] and \
                solver.mesh.n_intervals == history["intervals"]:
            total = solver.transcription.nlp["g"].numel()
            return str(total) if solver.screen is None else f"{total} ({solver.screen.n_kept})"
    return ""


def _ipopt_stats(planner: Planner, mesh) -> dict:
    """IPOPT's timing statistics of the last solve on ``mesh`` (CasADi ``stats()``)."""
    solver = _built(planner, mesh)
    # The last solve ran on the primal-dual-start nlpsol if there is one, else the main one.
    for nlpsol in (solver._warm_nlpsols.get("mesh"), solver._nlpsol):
        if nlpsol is not None:
            try:
                return nlpsol.stats()
            except RuntimeError:  # never evaluated
                continue
    return {}


def _cpu() -> float:
    """CPU seconds of this process and its finished children (e.g. the C compiler)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


class _Stages:
    """CPU and wall seconds of consecutive stages, printed as one table."""

    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float]] = []
        self._cpu, self._wall = _cpu(), time.perf_counter()

    def mark(self, name: str) -> None:
        """A stage that ends now."""
        self.mark_at(name, _cpu(), time.perf_counter())

    def mark_at(self, name: str, cpu: float, wall: float) -> None:
        """A stage that ended at an earlier (CPU, wall) reading."""
        self.rows.append((name, cpu - self._cpu, wall - self._wall))
        self._cpu, self._wall = cpu, wall

    def table(self) -> str:
        total_cpu = sum(r[1] for r in self.rows)
        lines = ["| stage | CPU s | share of CPU | wall s |", "|---|---:|---:|---:|"]
        lines += [f"| {name} | {cpu:.2f} | {100 * cpu / total_cpu:.0f} % | {wall:.2f} |"
                  for name, cpu, wall in self.rows]
        lines.append(f"| total | {total_cpu:.2f} | | {sum(r[2] for r in self.rows):.2f} |")
        return "\n".join(lines)


def plan_stages(config_path: str = "examples/paper_case.toml") -> _Stages:
    """The stages of ``flexmotion plan`` (the CLI's steps, each timed; files to a temp dir).

    Planning is split at the pipeline's first mesh line and around the Planner's
    verification: the starting mesh, the refinement (every refined mesh's build and solve),
    the verification, the cross-check from a shorter guess
    (:func:`flexmotion.planning.diagnose.plan_with_retries`); the outputs at
    :func:`~flexmotion.planning.run.write_plan`'s progress lines (the CLI's own call).
    """
    stages = _Stages()
    from flexmotion.planning import load_config, setup_from_config
    from flexmotion.planning.diagnose import plan_with_retries
    from flexmotion.planning.run import write_plan
    from flexmotion.report import html, plan_figures, plan_report  # noqa: F401 (timed here)

    stages.mark("imports (planning, report)")
    config = load_config(config_path)
    planner = setup_from_config(config)

    def progress(line: str) -> None:
        if line.startswith("mesh 0:"):
            stages.mark("starting mesh: model, build, solve, error estimate")

    verify = planner._verify  # timed from outside: the stages around the verification

    def timed_verify(run, solution):
        stages.mark("refinement: refined builds, solves, error estimates")
        verification = verify(run, solution)
        stages.mark("verification: re-simulation, dense and table checks")
        return verification

    planner._verify = timed_verify
    result = plan_with_retries(planner, config.move, progress=progress)
    stages.mark("cross-check from a shorter guess")
    refine_cpu = result.timings.get("build", 0.0) + result.timings.get("solve", 0.0)
    print(f"t_f {1e3 * result.t_f:.6f} ms ({result.status}); the plan's own timings (wall): "
          + ", ".join(f"{k} {v:.2f} s" for k, v in result.timings.items())
          + f"; build + solve {refine_cpu:.2f} s; verification passed: "
          + f"{result.verification.passed if result.verification else None}")
    stage_of = {"figures written": "controller table, summary, Figure 4 (8 PNGs)",
                "comparison with the baselines written":
                    "comparison: plan + 4 baselines simulated, tables, figures",
                "animation written": "animation GIF", "report written": "report.html"}

    def written(line: str) -> None:
        if line in stage_of:
            stages.mark(stage_of[line])

    write_plan(result, Path(tempfile.mkdtemp(prefix="flexmotion-bench-")) / "plan",
               progress=written)
    return stages


def _peak_rss_mb() -> float:
    """The process's peak resident set so far (MB; ``ru_maxrss`` is in kB on Linux)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _nlp_size(planner: Planner, mesh) -> str:
    """Variables, constraints and the nonzeros of the Jacobian and Hessian IPOPT gets."""
    tr = _built(planner, mesh).transcription
    n, m = tr.nlp["x"].numel(), tr.nlp["g"].numel()
    jac, hess = tr.options.get("jac_g"), tr.options.get("hess_lag")
    if jac is None or hess is None:
        return f"{n} variables, {m} constraints"
    return (f"{n} variables, {m} constraints, {jac.sparsity_out(1).nnz()} Jacobian and "
            f"{hess.sparsity_out(0).nnz()} Hessian nonzeros")


def run(label: str, *, refine: bool, formulation: str = "inverse", moves: bool = False,
        dual_start: bool = True, screening: bool = True):
    params, limits = reference_parameters()
    shared, screen = planner_module.PRIMAL_DUAL_SHARE, planner_module.PATH_SCREENING
    if not dual_start:
        planner_module.PRIMAL_DUAL_SHARE = None
    if not screening:
        planner_module.PATH_SCREENING = None
    try:
        return _run(label, params, limits, refine=refine, formulation=formulation, moves=moves)
    finally:
        planner_module.PRIMAL_DUAL_SHARE, planner_module.PATH_SCREENING = shared, screen


def _run(label, params, limits, *, refine, formulation, moves):
    cpu, wall = _cpu(), time.perf_counter()
    planner = Planner(params, limits, mesh=MeshOptions(refine=refine), formulation=formulation)
    model = time.perf_counter() - wall
    result = planner.plan(PAPER_MOVE, verify=False)
    cpu_first, wall_first = _cpu() - cpu, time.perf_counter() - wall
    t = result.timings
    first = result.solution.mesh
    point = _built(planner, planner.start_mesh).transcription.point
    print(f"\n== {label} ==")
    print(f"{'model build':<28}{model:8.2f} s wall")
    print(f"{'NLP + IPOPT build':<28}{t['build']:8.2f} s wall")
    print(f"{'IPOPT solve(s)':<28}{t['solve']:8.2f} s wall (CPU: the total below)")
    print(f"{'first move, total':<28}{wall_first:8.2f} s wall {cpu_first:8.2f} s CPU "
          f"(build + solve {t['build'] + t['solve']:.2f} s)")
    print(f"{'t_f':<28}{1e3 * result.t_f:12.7f} ms  ({result.status})")
    print(f"{'mesh solves':<28}{len(result.mesh_history):8d}  final {first.n_intervals} "
          f"intervals / {first.n_points} points; refinement: {result.refinement}")
    print(f"{'IPOPT iterations':<28}" + ", ".join(str(h["iterations"])
                                                for h in result.mesh_history))
    if refine:
        print("| mesh | intervals | points | IPOPT its | build s | solve s | t_f ms | "
              "dynamics error | limit overshoot | NLP rows (screened) |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for k, h in enumerate(result.mesh_history):
            error = "" if h["max_error"] is None else f"{h['max_error']:.2e}"
            path = h.get("max_path_excess")
            path = "" if path is None else f"{path:.2e}"
            print(f"| {k} | {h['intervals']} | {h['points']} | {h['iterations']} | "
                  f"{h['build_time_s']:.2f} | {h['solve_time_s']:.2f} | "
                  f"{1e3 * h['t_f_s']:.4f} | {error} | {path} | {_rows(planner, h)} |")
    print(f"{'per-point function':<28}{point.n_instructions():8d} instructions")
    print(f"{'final NLP':<28}{_nlp_size(planner, first)}")
    print(f"{'peak RSS of the process':<28}{_peak_rss_mb():8.0f} MB (so far in this run)")
    stats = _ipopt_stats(planner, first)
    for key in ("t_wall_nlp_hess_l", "t_wall_nlp_jac_g", "t_wall_nlp_g", "t_wall_total"):
        if key in stats:
            print(f"  {key:<26}{stats[key]:8.3f} s")
    its = max(1, int(stats.get("iter_count", 0)))
    hess, jac = stats.get("t_wall_nlp_hess_l", 0.0), stats.get("t_wall_nlp_jac_g", 0.0)
    evals = sum(v for k, v in stats.items()
                if k.startswith(("t_wall_nlp_", "t_wall_callback")))
    rest = result.mesh_history[-1]["solve_time_s"] - evals  # the last solve is on `first`
    print(f"{'final mesh, ms / iteration':<28}{1e3 * rest / its:8.1f} IPOPT + MUMPS, "
          f"{1e3 * hess / its:.1f} Hessian, {1e3 * jac / its:.1f} Jacobian, "
          f"{1e3 * (evals - hess - jac) / its:.1f} other evaluations and callback ({its} "
          "iterations)")
    if moves:
        print(f"{'next moves (cached NLP)':<28}")
        for move in OTHER_MOVES:
            cpu, wall = time.process_time(), time.perf_counter()
            other = planner.plan(move, verify=False)
            print(f"  to ({1e3 * move.goal[0]:.1f}, {1e3 * move.goal[1]:.1f}) mm: "
                  f"t_f {1e3 * other.t_f:8.4f} ms, {time.perf_counter() - wall:6.2f} s wall, "
                  f"{time.process_time() - cpu:6.2f} s CPU, build "
                  f"{other.timings['build']:.2f} s wall ({other.status}), "
                  f"{len(other.mesh_history)} solves, final {other.solution.mesh.n_points} "
                  f"points, peak RSS {_peak_rss_mb():.0f} MB")
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--refine", action="store_true", help="also the refined run")
    parser.add_argument("--implicit", action="store_true", help="also the implicit form")
    parser.add_argument("--moves", action="store_true", help="next-move times")
    parser.add_argument("--plan", action="store_true",
                        help="only the stages of `flexmotion plan` on the paper case")
    parser.add_argument("--baseline", action="store_true",
                        help="with --refine: again with primal starts on the refined meshes")
    parser.add_argument("--no-screening", action="store_true",
                        help="with --refine: again with every path row on the refined meshes "
                        "(the planner before path-row screening), first")
    parser.add_argument("--fresh-cache", action="store_true",
                        help="an empty compiled-derivative cache (FLEXMOTION_CACHE_DIR)")
    parser.add_argument("--default-allocator", action="store_true",
                        help="glibc's default allocator policy instead of the one the "
                        "flexmotion command sets for itself (flexmotion.allocator)")
    args = parser.parse_args(argv)
    if args.fresh_cache:
        os.environ["FLEXMOTION_CACHE_DIR"] = tempfile.mkdtemp(prefix="flexmotion-cache-")
    kept = False if args.default_allocator else keep_freed_memory()
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; compiled "
          f"derivatives cache {'empty (fresh)' if args.fresh_cache else 'as found'}; "
          f"allocator: {'freed memory kept, as the command' if kept else 'default'}")
    if args.plan:
        print(plan_stages().table())
        return 0
    run("paper case, fixed 6 x 10 mesh", refine=False, moves=args.moves)
    if args.refine:
        if args.no_screening:
            run("baseline: refined, every path row", refine=True, moves=args.moves,
                screening=False)
        run("paper case, refined to 1e-6", refine=True, moves=args.moves)
        if args.baseline:
            run("baseline: refined, primal starts only (compiled code already loaded)",
                refine=True, moves=False, dual_start=False)
    if args.implicit:
        run("paper case, 6 x 10, implicit dynamics r(q, v, D·V, τ)", refine=False,
            formulation="implicit")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
