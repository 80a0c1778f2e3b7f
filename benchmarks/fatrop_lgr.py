"""FATROP against IPOPT + MUMPS on the paper's move, with the LGR transcription in stage order.

Run with ``OPENBLAS_NUM_THREADS=1 python benchmarks/fatrop_lgr.py`` (``--refined`` adds the
final mesh of the refined plan, started from the 6 × 10 solution). A feasibility study, not
a solver of the planner: FATROP (Vanroye et al., IROS 2023, shipped in CasADi's wheel) is an
interior-point method whose Riccati recursion exploits the stage structure of an optimal-
control NLP, detected by CasADi from the sparsity when the variables and constraints come
stage by stage and each stage ends with the gap-closing rows x_{k+1} − F_k(x_k, u_k) = 0.

flexmotion's transcription (:mod:`flexmotion.ocp.transcription`) writes the Radau defects
X·Dᵀ − (h/2)·F over all nodes of an interval at once, which has no such form. Here the same
collocation is written in its integral form, interval k a stage: with D = [d₀ | D₁] the
interval's Radau differentiation matrix (N × (N + 1)) and A = D₁⁻¹ (so D·1 = 0 gives
X_{1..N} = X₀ + (h/2)·A·F), the stage state is the interval's first node x_k (and the final
time, carried as a constant state), its controls are the N − 1 interior node states and the N
points' controls, the interior rows X_j − X₀ − (h/2)·A_j·F = 0 and the path rows at the N
points are stage constraints, and the last row of A (the LGR weights) closes the gap,
x_{k+1} = x_k + (h/2)·Σ w_m F_m. The same NLP (CasADi SX, exact Hessian, the planner's
scales) goes to IPOPT with the planner's options and to FATROP, from the same start; the
table prints CPU beside wall time, iterations and t_f, and flexmotion's own Solver on the
same mesh from the same start for reference.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from benchmarks.planner import PAPER_MOVE, _cpu  # noqa: E402
from flexmotion import ocp  # noqa: E402
from flexmotion.ocp.collocation import lgr_differentiation_matrix  # noqa: E402
from flexmotion.ocp.solve import initial_guess  # noqa: E402
from flexmotion.planning import MeshOptions, Planner  # noqa: E402
from flexmotion.planning.planner import PLANNER_IPOPT  # noqa: E402
from flexmotion.robots import reference_parameters  # noqa: E402

TOLERANCE = 1e-8  # both solvers' tolerance, the planner's
#: FATROP's iteration cap: from the planner's starts it did not converge in 1000 iterations on
#: the 6 × 10 mesh (132.7 s CPU), so the study stops it early and reports ms per iteration.
FATROP_MAX_ITERATIONS = 60


def _integration_matrix(degree: int) -> np.ndarray:
    """A with X_{1..N} = X₀ + (h/2)·A·F on one interval (A = D₁⁻¹, D = [d₀ | D₁])."""
    return np.linalg.inv(lgr_differentiation_matrix(degree)[:, 1:])


def stage_nlp(problem: ocp.Problem, mesh: ocp.Mesh, scales) -> dict:
    """The LGR NLP of ``problem`` on ``mesh`` in stage order (scaled like the transcription).

    Returns a dict: ``nlp``, ``lbx``, ``ubx``, ``lbg``, ``ubg``, ``equality`` and ``pack``
    (unscaled nodes/points guess → w).
    """
    nx, nu = problem.n_x, problem.n_u
    sx, su, ts, sj = scales.x, scales.u, scales.time, scales.objective
    path = problem.path_constraints[0]
    spath = scales.path
    dynamics = problem.dynamics.function
    lagrange = problem.objective.lagrange
    omega = mesh.quadrature_weights
    x_lo = np.array([v.lower for v in problem.states]) / sx
    x_hi = np.array([v.upper for v in problem.states]) / sx
    u_lo = np.array([v.lower for v in problem.controls]) / su
    u_hi = np.array([v.upper for v in problem.controls]) / su
    time_box = problem.final_time
    t_lo, t_hi = time_box.lower / ts, time_box.upper / ts
    start = np.array(list(problem.boundary_bounds("initial")[0])) / sx
    goal = np.array(list(problem.boundary_bounds("final")[0])) / sx
    p = ca.SX(0, 1)

    w, lbx, ubx, g, lbg, ubg, f = [], [], [], [], [], [], 0

    def rows(expr, lower, upper):
        g.append(expr)
        lbg.append(np.broadcast_to(lower, (expr.numel(),)))
        ubg.append(np.broadcast_to(upper, (expr.numel(),)))

    xk, tk = ca.SX.sym("x0", nx), ca.SX.sym("T0")
    for k, degree in enumerate(mesh.degrees):
        interior = [ca.SX.sym(f"X{k}_{j}", nx) for j in range(1, degree)]
        controls = [ca.SX.sym(f"U{k}_{m}", nu) for m in range(degree)]
        w += [xk, tk, *controls, *interior]
        lbx += [x_lo, [t_lo], *[u_lo] * degree, *[x_lo] * len(interior)]
        ubx += [x_hi, [t_hi], *[u_hi] * degree, *[x_hi] * len(interior)]
        nodes = [xk, *interior]
        half_step = tk * ts * mesh.fractions[k] / 2.0
        first = int(mesh.offsets[k])
        rates, path_rows = [], []
        for m in range(degree):
            x, u = sx * nodes[m], su * controls[m]
            rates.append(ca.vertcat(dynamics(x, u, 0.0, p)) / sx)
            path_rows.append(ca.vertcat(path.function(x, u, 0.0, p)) / spath)
            if lagrange is not None:
                f += tk * ts * omega[first + m] * lagrange(x, u, 0.0, p) / sj
        rates = ca.horzcat(*rates)  # (nx, N)
        a = _integration_matrix(degree)
        # the stage's gap-closing rows first (CasADi's structure detection walks them as the
        # identity on x_{k+1}), then its own constraints
        x_next, t_next = ca.SX.sym(f"x{k + 1}", nx), ca.SX.sym(f"T{k + 1}")
        rows(ca.vertcat(x_next - xk - half_step * rates @ ca.DM(a[-1]), t_next - tk), 0.0, 0.0)
        if k == 0:
            rows(xk - start, 0.0, 0.0)
        for j in range(1, degree):
            rows(nodes[j] - xk - half_step * rates @ ca.DM(a[j - 1]), 0.0, 0.0)
        for point_rows in path_rows:
            rows(point_rows, path.lower / spath, path.upper / spath)
        xk, tk = x_next, t_next
    w += [xk, tk]
    lbx += [x_lo, [t_lo]]
    ubx += [x_hi, [t_hi]]
    rows(xk - goal, 0.0, 0.0)
    f += tk * ts / sj  # minimum time (the Mayer term)
    lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)

    def pack(guess: dict) -> np.ndarray:
        x, u = guess["x"] / sx[:, None], guess["u"] / su[:, None]
        tf = guess["tf"] / ts
        parts = []
        for k, degree in enumerate(mesh.degrees):
            first = int(mesh.offsets[k])
            parts += [x[:, first], [tf], *[u[:, first + m] for m in range(degree)],
                      *[x[:, first + j] for j in range(1, degree)]]
        parts += [x[:, -1], [tf]]
        return np.concatenate([np.ravel(q) for q in parts])

    return {"nlp": {"x": ca.vertcat(*w), "f": f, "g": ca.vertcat(*g)},
            "lbx": np.concatenate(lbx), "ubx": np.concatenate(ubx), "lbg": lbg, "ubg": ubg,
            "equality": (lbg == ubg).tolist(), "pack": pack, "time_scale": ts}


def _timed(label, solver, args, final_time) -> str:
    cpu, wall = _cpu(), time.perf_counter()
    result = solver(**args)
    cpu, wall = _cpu() - cpu, time.perf_counter() - wall
    stats = solver.stats()
    status = stats.get("unified_return_status", stats.get("return_status"))
    iterations = int(stats.get("iter_count", 0))
    return (f"| {label} | {cpu:.3f} | {wall:.3f} | {iterations} "
            f"({1e3 * cpu / max(iterations, 1):.1f} ms CPU each) | "
            f"{1e3 * final_time(result):.7f} | {status} |")


def compare(problem, mesh, scales, guess: dict, reference: str) -> list[str]:
    """Table rows: IPOPT and FATROP on the stage-ordered NLP from ``guess``."""
    cpu = _cpu()
    built = stage_nlp(problem, mesh, scales)
    build_cpu = _cpu() - cpu
    nlp, ts = built["nlp"], built["time_scale"]
    args = {"x0": built["pack"](guess), "lbx": built["lbx"], "ubx": built["ubx"],
            "lbg": built["lbg"], "ubg": built["ubg"]}

    def final_time(result):  # the last stage's time state
        return float(result["x"][-1]) * ts

    rows = [f"| {mesh.n_intervals} intervals, {mesh.n_points} points: stage NLP "
            f"{nlp['x'].numel()} × {nlp['g'].numel()} built in {build_cpu:.2f} s CPU | | | | | |",
            reference]
    cpu = _cpu()
    ipopt = ca.nlpsol("ipopt_stage", "ipopt", nlp, {
        "print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "tol": TOLERANCE,
                                       "mu_strategy": "adaptive", **PLANNER_IPOPT}})
    rows.append(f"| (IPOPT set-up {_cpu() - cpu:.2f} s CPU) | | | | | |")
    rows.append(_timed("IPOPT + MUMPS, stage NLP", ipopt, args, final_time))
    cpu = _cpu()
    try:
        fatrop = ca.nlpsol("fatrop_stage", "fatrop", nlp, {
            "print_time": False, "structure_detection": "auto",
            "equality": built["equality"], "expand": True,
            "fatrop": {"print_level": 0, "tol": TOLERANCE,
                       "max_iter": FATROP_MAX_ITERATIONS}})
    except RuntimeError as exc:
        rows.append(f"| FATROP | refused: {str(exc).splitlines()[-1][:160]} | | | | |")
        return rows
    rows.append(f"| (FATROP set-up {_cpu() - cpu:.2f} s CPU) | | | | | |")
    rows.append(_timed("FATROP, stage NLP", fatrop, args, final_time))
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--refined", action="store_true",
                        help="also the refined plan's final mesh (from the 6 × 10 solution)")
    args = parser.parse_args(argv)
    params, limits = reference_parameters()
    planner = Planner(params, limits, mesh=MeshOptions(refine=args.refined))
    run = planner._start(PAPER_MOVE, planner.limits, None, lambda line: None)
    problem, quintic = run.problem, planner._first_guess(run)
    mesh = planner.start_mesh
    solver, _ = planner.solver(mesh, problem, quintic)
    cpu, wall = _cpu(), time.perf_counter()
    coarse = solver.solve(problem, guess=quintic)
    reference = (f"| flexmotion's Solver (its own NLP, {solver.transcription.nlp['x'].numel()} "
                 f"× {solver.transcription.nlp['g'].numel()}, the quintic guess) | "
                 f"{_cpu() - cpu:.3f} | "
                 f"{time.perf_counter() - wall:.3f} | {coarse.iterations} | "
                 f"{1e3 * coarse.final_time:.7f} | {coarse.status} |")
    print("| solve | CPU s | wall s | iterations | t_f ms | status |")
    print("|---|---:|---:|---:|---:|---:|")
    lines = compare(problem, mesh, solver.transcription.scales,
                    initial_guess(problem, mesh, quintic), reference)
    print("\n".join(lines), flush=True)
    if args.refined:
        final = planner.plan(PAPER_MOVE, verify=False).solution
        fine = final.mesh
        fine_solver, _ = planner.solver(fine, final.problem, coarse)
        cpu, wall = _cpu(), time.perf_counter()
        again = fine_solver.solve(final.problem, guess=coarse)
        reference = (f"| flexmotion's Solver, primal start from the 6 × 10 solution | "
                     f"{_cpu() - cpu:.3f} | {time.perf_counter() - wall:.3f} | "
                     f"{again.iterations} | {1e3 * again.final_time:.7f} | {again.status} |")
        print("\n".join(compare(final.problem, fine, fine_solver.transcription.scales,
                                initial_guess(final.problem, fine, coarse), reference)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
