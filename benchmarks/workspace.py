"""Plans across the workspace with the default settings: verified, and right on a re-check?

Draws seeded random moves of the reference robot (start and goal uniform in x 80–300 mm,
y 30–230 mm, φ ±10°; a pair is kept when both ends and the straight line between them pass
the planner's reachability and singularity checks) and plans each as ``flexmotion plan``
does with the default settings (refinement on, retries and the cross-check of
:func:`~flexmotion.planning.diagnose.plan_with_retries`). For every move it records:

- the exit code the CLI would give (0 verified, 1 failed) and, for failures, the one-line
  diagnosis;
- an independent re-check of the exported table: ``trajectory.csv`` written by
  :func:`~flexmotion.planning.run.write_plan`, read back and every limit recomputed from its
  columns here (not by the verification's code), the torque rate as the rows' differences;
  and the same state limits on the plan sampled at 100 kHz (``trajectory_table`` at 1e5 Hz);
- CPU time (process + children) and wall time.

It prints one row per move and the summary: verified fraction, exit-0 plans with any limit
over 0.1 % on the re-check, CPU per move (median, max). Rows are appended to ``--jsonl`` as
they finish, so a long run can be summarised while it runs (``--summarise FILE ...``), and a
rerun skips the moves its file already holds. ``--shard K/N`` plans every N-th move, so N
processes share a run; ``--reverse`` with ``--skip OTHER.jsonl`` lets one more process work
through a shard from its end.

Run: ``OPENBLAS_NUM_THREADS=1 python -m benchmarks.workspace --moves 100`` (about 20 s of
CPU per move on one core); ``--moves 25`` for a subset (the first 25 of the same seeded
sequence).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from flexmotion.errors import FlexmotionError  # noqa: E402
from flexmotion.planning import Move, PlanConfig, plan_from_config  # noqa: E402
from flexmotion.planning.outputs import read_csv  # noqa: E402
from flexmotion.planning.run import (  # noqa: E402
    TRAJECTORY_FILE,
    robot_and_limits,
    setup_from_config,
    trajectory_table,
    write_plan,
)

#: The benchmark's own seed (not the batch example's).
SEED = 16_2026
#: The sampled workspace (mm, mm, deg).
X_MM, Y_MM, PHI_DEG = (80.0, 300.0), (30.0, 230.0), (-10.0, 10.0)
#: Shortest move kept (m): shorter pairs are redrawn.
MIN_DISTANCE = 5e-3
#: A limit counts as exceeded above (1 + this) × its bound, as in the verification.
TOLERANCE = 1e-3
#: Rate of the dense re-export of the plan (Hz).
DENSE_RATE_HZ = 1e5
DEG = math.pi / 180.0
#: rad/s -> rpm (the table's motor speeds are SI, the speed limit is in rpm).
RAD_S_TO_RPM = 30.0 / math.pi


def cpu_seconds() -> float:
    """CPU time of this process and its waited-for children (s)."""
    own, children = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                     resource.RUSAGE_CHILDREN))
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def draw_moves(count: int, seed: int) -> list[Move]:
    """``count`` reachable moves, always the same for one seed (the first n of a longer run
    are the same as those of a shorter one)."""
    planner = setup_from_config(PlanConfig(move=Move((0.1875, 0.108, 0.0),
                                                     (0.2, 0.108, 0.0))))
    rng = np.random.default_rng(seed)
    moves = []
    while len(moves) < count:
        ends = [(1e-3 * rng.uniform(*X_MM), 1e-3 * rng.uniform(*Y_MM),
                 DEG * rng.uniform(*PHI_DEG)) for _ in range(2)]
        move = Move(*ends)
        if move.distance < MIN_DISTANCE:
            continue
        try:
            planner.check_move(move)
        except FlexmotionError:
            continue
        moves.append(move)
    return moves


def recheck_table(columns: dict, limits, params) -> dict[str, float]:
    """Every limit's largest value/bound − 1 over a table's rows, computed from its columns.

    The table's SI columns: link-side ``tau{i}_Nm``, motor-side ``motor_speed{i}_rad_s``,
    ``kappa{i}_1_m``, ``dx_m``, ``dy_m``, ``t_s``.
    """
    tau = np.vstack([columns[f"tau{i}_Nm"] for i in (1, 2, 3)])
    speed = RAD_S_TO_RPM * np.vstack([columns[f"motor_speed{i}_rad_s"] for i in (1, 2, 3)])
    kappa = np.vstack([columns[f"kappa{i}_1_m"] for i in (1, 2, 3)])
    stress = params.youngs_modulus * params.thickness / 2.0 * np.abs(kappa)
    envelope = np.abs(tau) + limits.gamma0 * np.abs(speed)
    out = {
        "torque": np.abs(tau).max() / limits.torque_max,
        "envelope": envelope.max() / (limits.torque_max + limits.gamma0 * limits.n0),
        "speed": np.abs(speed).max() / limits.speed_max_rpm,
        "stress": stress.max() / limits.stress_max,
        "dx": np.abs(columns["dx_m"]).max() / limits.dx_max,
        "dy": np.abs(columns["dy_m"]).max() / limits.dy_max,
        "torque_rate": (np.abs(np.diff(tau, axis=1)) / np.diff(columns["t_s"])).max()
        / limits.torque_rate_max,
    }
    return {name: float(value - 1.0) for name, value in out.items()}


def plan_one(index: int, move: Move, *, log: Path | None = None) -> dict:
    """Plan one move as the CLI does; re-check what it exported (progress lines to ``log``)."""
    config = PlanConfig(move=move)
    params, limits = robot_and_limits(config)
    cpu, wall = cpu_seconds(), time.perf_counter()
    row = {"move": index, "start": list(move.start), "goal": list(move.goal)}
    try:
        if log is None:
            result = plan_from_config(config)
        else:
            with log.open("w", encoding="utf-8") as sink:
                result = plan_from_config(
                    config, progress=lambda line: print(line, file=sink, flush=True))
    except FlexmotionError as error:  # the CLI's exit code 2 (the draw keeps only valid moves)
        row.update(exit=2, diagnosis=str(error).splitlines()[0])
        result = None
    row["cpu_s"] = cpu_seconds() - cpu
    row["wall_s"] = time.perf_counter() - wall
    if result is None:
        return row
    row.update(exit=0 if result.success else 1, t_f_ms=1e3 * result.t_f,
               points=int(result.solution.mesh.n_points), refinement=result.refinement,
               diagnosis=result.failure_reason(),
               meshes=[[h["kind"], h["points"], h["iterations"], h["status"],
                        round(h["solve_time_s"], 2)] for h in result.mesh_history])
    if result.nlp_success:
        with tempfile.TemporaryDirectory() as out:
            write_plan(result, out, figures=False, animation=False, comparison=False,
                       report=False)
            directory = Path(out) if result.success else Path(out) / "failed"
            table = read_csv(directory / TRAJECTORY_FILE)
        row["table"] = recheck_table(table, limits, params)
        dense = recheck_table(trajectory_table(result, rate_hz=DENSE_RATE_HZ), limits, params)
        row["dense"] = dense
    return row


def summarise(rows: list[dict], *, expected: int | None = None) -> str:
    """The summary table (markdown); labelled partial when fewer than ``expected`` rows."""
    n = len(rows)
    verified = [r for r in rows if r.get("exit") == 0]
    wrong = [r for r in verified
             if max(r["table"].values()) > TOLERANCE
             or max(v for k, v in r["dense"].items() if k != "torque_rate") > TOLERANCE]
    cpu = np.array([r["cpu_s"] for r in rows])
    partial = ([f"**Partial: {n} of {expected} moves finished.**", ""]
               if expected is not None and n < expected else [])
    lines = [*partial,
        "| moves | verified (exit 0) | exit-0 plans over 0.1 % on the re-check | "
        "CPU per move median / max (s) |",
        "|---|---|---|---|",
        f"| {n} | {len(verified)} ({100 * len(verified) / max(n, 1):.0f} %) | {len(wrong)} | "
        f"{np.median(cpu):.1f} / {cpu.max():.1f} |",
        "",
        "| # | exit | t_f (ms) | points | CPU (s) | worst on table (1 kHz) | worst state limit "
        "at 100 kHz | diagnosis |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        table = r.get("table", {})
        dense = {k: v for k, v in r.get("dense", {}).items() if k != "torque_rate"}
        worst_table = (max(table.items(), key=lambda kv: kv[1]) if table else ("", math.nan))
        worst_dense = (max(dense.items(), key=lambda kv: kv[1]) if dense else ("", math.nan))
        lines.append(
            f"| {r['move']} | {r['exit']} | {r.get('t_f_ms', math.nan):.2f} | "
            f"{r.get('points', '')} | {r['cpu_s']:.1f} | {worst_table[0]} "
            f"{100 * worst_table[1]:+.3f} % | {worst_dense[0]} {100 * worst_dense[1]:+.3f} % | "
            f"{r.get('diagnosis', '')[:160]} |")
    return "\n".join(lines)


def _planned(paths) -> set[int]:
    """The moves that rows files already hold."""
    return {json.loads(line)["move"] for path in paths if path.exists()
            for line in path.read_text().splitlines() if line.strip()}


def _shard(text: str) -> tuple[int, int]:
    """``K/N`` with 1 ≤ K ≤ N."""
    try:
        shard, shards = (int(part) for part in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard must be K/N, got {text!r}") from None
    if not 1 <= shard <= shards:
        raise argparse.ArgumentTypeError(f"--shard K/N needs 1 <= K <= N, got {text!r}")
    return shard, shards


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--moves", type=int, default=100)
    parser.add_argument("--seed", type=int, default=SEED)
    parser.add_argument("--first", type=int, default=0, help="skip the first N moves")
    parser.add_argument("--shard", type=_shard, default=(1, 1), metavar="K/N",
                        help="plan only the moves whose index is K-1 modulo N (run N shards "
                        "as N processes appending to their own --jsonl; --summarise merges)")
    parser.add_argument("--jsonl", type=Path, default=Path("workspace_rows.jsonl"))
    parser.add_argument("--summarise", type=Path, nargs="+", default=None,
                        help="print the summary of rows files (merged, by move; labelled "
                        "partial when fewer than --moves) and exit")
    parser.add_argument("--reverse", action="store_true",
                        help="plan the selected moves from the last to the first (a second "
                        "process on the same shard meets the first one half way; "
                        "--summarise keeps one row per move)")
    parser.add_argument("--skip", type=Path, nargs="*", default=[],
                        help="rows files (re-read before each move) whose moves are skipped")
    parser.add_argument("--log-dir", type=Path, default=None,
                        help="write each move's progress lines to DIR/moveNNN.log")
    args = parser.parse_args(argv)
    if args.log_dir is not None:
        args.log_dir.mkdir(parents=True, exist_ok=True)
    if args.summarise is not None:
        rows = {}
        for path in (p for p in args.summarise if p.exists()):
            for line in path.read_text().splitlines():
                if line.strip():
                    row = json.loads(line)
                    rows[row["move"]] = row  # a move planned twice: the later row
        print(summarise([rows[k] for k in sorted(rows)], expected=args.moves))
        return 0
    moves = draw_moves(args.moves, args.seed)
    rows, shard, shards = [], *args.shard
    order = list(enumerate(moves))
    for index, move in (reversed(order) if args.reverse else order):
        if (index < args.first or index % shards != shard - 1
                or index in _planned([args.jsonl, *args.skip])):
            continue
        log = None if args.log_dir is None else args.log_dir / f"move{index:03d}.log"
        row = plan_one(index, move, log=log)
        rows.append(row)
        with args.jsonl.open("a", encoding="utf-8") as handle:
            handle.write(json.dumps(row) + "\n")
        print(f"move {index}: exit {row['exit']}, CPU {row['cpu_s']:.1f} s, "
              f"{row.get('diagnosis', '') or 'verified'}", flush=True)
    print(summarise(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
