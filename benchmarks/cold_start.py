"""Cold starts across the workspace (issue 10): does the default guess converge on every move?

Plans a set of moves of the reference robot — short and long, along x, along y, diagonal,
with rotation, and a few random pairs drawn the way ``flexmotion batch`` draws them
(:func:`flexmotion.batch.moves.generate_moves`, both ends checked by the robot's
``check_pose``) — from the default cold start on the paper's 6 × 10 mesh, without
refinement, and prints per move: IPOPT iterations of the first solve and of all solves,
status, t_f, whether the verification passed, and the rigid robot's t_f (a lower bound).

Run with ``OPENBLAS_NUM_THREADS=1 python benchmarks/cold_start.py`` (``--random N`` random
pairs, ``--only i,j`` a subset by row number, ``--no-verify`` to skip the verification and
the back-off, ``--retries`` to plan through :func:`~flexmotion.planning.diagnose.plan_with_retries`
as the CLI does, ``--max-iterations`` the IPOPT cap). Wall and CPU time are both given
because the machine is shared.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flexmotion.batch.config import MovesSpec  # noqa: E402
from flexmotion.batch.moves import generate_moves  # noqa: E402
from flexmotion.errors import ModelError  # noqa: E402
from flexmotion.planning import MeshOptions, Move, SolverOptions, planner_for  # noqa: E402
from flexmotion.planning.diagnose import plan_with_retries  # noqa: E402
from flexmotion.robots import reference_parameters  # noqa: E402

#: The centroid of the base triangle: the paper's start pose (m).
X0, Y0 = 0.1875, 0.1875 / math.sqrt(3.0)
DEG = math.pi / 180.0
#: Named moves (label, start, goal), SI; the grid of examples/batch_grid.toml spans ±60 mm.
MOVES = (
    ("paper: +30 mm x", (X0, Y0, 0.0), (X0 + 0.030, Y0, 0.0)),
    ("short: +5 mm x", (X0, Y0, 0.0), (X0 + 0.005, Y0, 0.0)),
    ("long: -60 mm x", (X0, Y0, 0.0), (X0 - 0.060, Y0, 0.0)),
    ("long: +60 mm x", (X0, Y0, 0.0), (X0 + 0.060, Y0, 0.0)),
    ("+30 mm y", (X0, Y0, 0.0), (X0, Y0 + 0.030, 0.0)),
    ("-30 mm y", (X0, Y0, 0.0), (X0, Y0 - 0.030, 0.0)),
    ("long: +60 mm y", (X0, Y0, 0.0), (X0, Y0 + 0.060, 0.0)),
    ("diagonal (+20, +20) mm", (X0, Y0, 0.0), (X0 + 0.020, Y0 + 0.020, 0.0)),
    ("diagonal (-40, -40) mm", (X0, Y0, 0.0), (X0 - 0.040, Y0 - 0.040, 0.0)),
    ("diagonal (+40, -40) mm", (X0, Y0, 0.0), (X0 + 0.040, Y0 - 0.040, 0.0)),
    ("diagonal (-15, +15) mm", (X0, Y0, 0.0), (X0 - 0.015, Y0 + 0.015, 0.0)),
    ("off-centre diagonal", (0.17, 0.10, 0.0), (0.20, 0.12, 0.0)),
    ("long diagonal (+60, +60)", (X0, Y0, 0.0), (X0 + 0.060, Y0 + 0.060, 0.0)),
    ("long diagonal (-60, -60)", (X0, Y0, 0.0), (X0 - 0.060, Y0 - 0.060, 0.0)),
    ("long diagonal (-60, +60)", (X0, Y0, 0.0), (X0 - 0.060, Y0 + 0.060, 0.0)),
    ("corner to corner", (X0 - 0.060, Y0 - 0.040, 0.0), (X0 + 0.060, Y0 + 0.040, 0.0)),
    ("rotation 10 deg", (X0, Y0, 0.0), (X0, Y0, 10 * DEG)),
    ("+30 mm x, +10 deg", (X0, Y0, 0.0), (X0 + 0.030, Y0, 10 * DEG)),
    ("(-20, +20) mm, -15 deg", (X0, Y0, 5 * DEG), (X0 - 0.020, Y0 + 0.020, -10 * DEG)),
)
#: Box and orientation range of the random pairs (the batch example's grid, ±10°).
RANDOM_X = (X0 - 0.060, X0 + 0.060)
RANDOM_Y = (Y0 - 0.060, Y0 + 0.060)
RANDOM_PHI = (-10 * DEG, 10 * DEG)
RANDOM_MIN_DISTANCE = 0.010


def moves(n_random: int, seed: int, reachable) -> list[tuple[str, Move]]:
    """The named moves, then ``n_random`` random reachable pairs (the batch's generator)."""
    out = [(label, Move(start, goal)) for label, start, goal in MOVES]
    if n_random:
        spec = MovesSpec(kind="random", count=n_random, seed=seed, x=RANDOM_X, y=RANDOM_Y,
                         phi=RANDOM_PHI, min_distance=RANDOM_MIN_DISTANCE)
        for move in generate_moves(spec, reachable=reachable):
            out.append((f"random #{move.index}", Move(move.start, move.goal)))
    return out


def _describe(move: Move) -> str:
    d = np.subtract(move.goal, move.start)
    return (f"({1e3 * move.start[0]:.1f}, {1e3 * move.start[1]:.1f}, "
            f"{math.degrees(move.start[2]):.0f}°) + ({1e3 * d[0]:+.1f}, {1e3 * d[1]:+.1f}, "
            f"{math.degrees(d[2]):+.0f}°)")


def _commit() -> str:
    """The tree's commit (the iteration counts depend on the collocation core's version)."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, cwd=Path(__file__).parent, check=False)
    except OSError:
        return "unknown"
    return out.stdout.strip() or "unknown"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--random", type=int, default=4, help="random pairs (default 4)")
    parser.add_argument("--seed", type=int, default=10)
    parser.add_argument("--only", default="", help="comma-separated row numbers")
    parser.add_argument("--no-verify", action="store_true")
    parser.add_argument("--no-rigid", action="store_true", help="skip the rigid lower bound")
    parser.add_argument("--retries", action="store_true", help="plan_with_retries (the CLI)")
    parser.add_argument("--max-iterations", type=int, default=SolverOptions().max_iterations)
    args = parser.parse_args(argv)
    params, limits = reference_parameters()
    mesh = MeshOptions(refine=False)
    solver = SolverOptions(max_iterations=args.max_iterations)
    planner = planner_for(params, limits, mesh=mesh, solver=solver)

    def reachable(pose) -> bool:
        try:
            planner.check_move(Move(pose, pose))
        except ModelError:
            return False
        return True

    rows = moves(args.random, args.seed, reachable)
    only = {int(v) for v in args.only.split(",") if v}
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; 6 x 10 mesh, no refinement, "
          f"IPOPT cap {args.max_iterations}; commit {_commit()}")
    header = (f"{'#':>2} {'move':<24} {'start + delta (mm, deg)':<38} {'guess ms':>8} "
              f"{'lim':>11} {'it1':>5} {'it all':>6} {'status':<10} {'t_f ms':>8} "
              f"{'verif':>5} {'rigid ms':>8} {'wall s':>7} {'cpu s':>6}")
    print(header)
    print("-" * len(header))
    totals = []
    for i, (label, move) in enumerate(rows):
        if only and i not in only:
            continue
        try:
            planner.check_move(move)
        except ModelError as exc:
            print(f"{i:2d} {label:<24} {_describe(move):<38} unusable: {exc}")
            continue
        cpu, wall = time.process_time(), time.perf_counter()
        plan = plan_with_retries if args.retries else type(planner).plan
        result = plan(planner, move, verify=not args.no_verify)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        first = result.mesh_history[0]["iterations"]
        total = sum(h["iterations"] for h in result.mesh_history)
        retries = result.guess.get("retries")
        status = "ok" if result.nlp_success else result.status[:10]
        if retries:
            status = f"{status}/r{len(retries) - 1}"
        verified = ("-" if result.verification is None
                    else "yes" if result.verification.passed else "NO")
        rigid = math.nan
        if not args.no_rigid:
            lower = planner.rigid_lower_bound(move)
            rigid = lower.t_f if lower.nlp_success else math.nan
        limiting = max(result.guess["limiting_durations_s"],
                       key=result.guess["limiting_durations_s"].get)
        print(f"{i:2d} {label:<24} {_describe(move):<38} "
              f"{1e3 * result.guess['duration_s']:8.2f} {limiting:>11} {first:5d} {total:6d} "
              f"{status:<10} {1e3 * result.t_f_at_limits:8.3f} {verified:>5} "
              f"{1e3 * rigid:8.3f} {wall:7.1f} {cpu:6.1f}", flush=True)
        totals.append((first, total, result.nlp_success, wall))
    if totals:
        firsts = [t[0] for t in totals]
        print(f"\n{len(totals)} moves: {sum(t[2] for t in totals)} converged; first-solve "
              f"IPOPT iterations median {int(np.median(firsts))}, max {max(firsts)}; "
              f"wall {sum(t[3] for t in totals):.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
