"""Batch throughput with 1 and 2 local workers, and what warm starts change.

Runs one small grid of moves around the paper's start pose three times, each into a fresh
directory: 1 worker cold, 2 workers cold, 1 worker with warm starts from the nearest solved
move (one worker so every move after the first has its neighbours solved before it). Prints
a Markdown table: throughput in moves per minute (wall time of the whole run, worker start-up
and model build included) and per CPU second (this process and its workers, which run as
child processes), the speed-up, mean solver iterations and solve time per move, and
how far the warm-started t_f are from the cold ones.

    OPENBLAS_NUM_THREADS=1 python benchmarks/batch.py          # plan job, 3 x 3 grid, 6 x 10
    OPENBLAS_NUM_THREADS=1 python benchmarks/batch.py --refine --grid 2
    OPENBLAS_NUM_THREADS=1 python benchmarks/batch.py --job estimate --grid 8

The machine is shared: run it when nothing else does, and compare runs of one sitting only.
"""

from __future__ import annotations

import os
import resource

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before NumPy loads
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from flexmotion.batch.config import parse_batch_config  # noqa: E402
from flexmotion.batch.runner import run_batch  # noqa: E402
from flexmotion.batch.store import ResultStore  # noqa: E402

START_MM = (187.5, 108.2532)


def config(args, workers: int, warm: str):
    """A grid of ``grid × grid`` goals within ±span mm of the start."""
    x, y = START_MM
    span = args.span
    intervals, degree = (int(v) for v in args.mesh.split("x"))
    return parse_batch_config({
        "moves": {"kind": "grid", "units": "mm", "start": list(START_MM),
                  "x": [x - span, x + span], "y": [y - span, y + span],
                  "nx": args.grid, "ny": args.grid},
        "batch": {"job": args.job, "workers": workers, "warm_start": warm,
                  "warm_start_radius": 2.0 * span * 1e-3, "time_limit": args.time_limit,
                  "verify": args.verify, "cross_check": args.cross_check},
        "mesh": {"intervals": intervals, "degree": degree, "refine": args.refine},
    })


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the batch's workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def measure(label: str, cfg, root: Path) -> dict:
    out = root / label.replace(" ", "_")
    start, cpu = time.perf_counter(), _cpu()
    summary = run_batch(cfg, out, progress=sys.stderr)
    wall, cpu = time.perf_counter() - start, _cpu() - cpu
    with ResultStore(out, readonly=True) as store:
        rows = store.rows()
    planned = [r for r in rows if r["t_f"] is not None]  # solved or unverified
    iterations = [r["iterations"] for r in planned if r["iterations"] is not None]
    return {
        "label": label, "workers": cfg.run.worker_count, "moves": summary.ran,
        "counts": ", ".join(f"{k} {v}" for k, v in sorted(summary.counts.items())),
        "wall": wall, "rate": 60.0 * summary.ran / wall, "cpu": cpu,
        "cpu_rate": summary.ran / cpu if cpu > 0 else float("nan"),
        "iterations": statistics.mean(iterations) if iterations else float("nan"),
        "solve_time": statistics.mean(r["solve_time"] for r in planned) if planned else
        float("nan"),
        "warm": summary.warm_started,
        "adopted": sum(r["verification"].get("cross_check_adopted", 0.0) == 1.0
                       for r in planned),
        "t_f": {r["key"]: r["t_f"] for r in planned},
        "by_key": {r["key"]: r for r in rows},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--job", choices=("plan", "estimate"), default="plan")
    parser.add_argument("--grid", type=int, default=3, help="goals per side (default 3)")
    parser.add_argument("--span", type=float, default=30.0, help="± goal range, mm")
    parser.add_argument("--time-limit", type=float, default=600.0, help="s per move")
    parser.add_argument("--mesh", default="6x10", help="initial mesh INTERVALSxDEGREE")
    parser.add_argument("--refine", action=argparse.BooleanOptionalAction, default=False,
                        help="hp mesh refinement to 1e-6 (minutes per move; default off)")
    parser.add_argument("--verify", action=argparse.BooleanOptionalAction, default=True,
                        help="verify each plan between nodes and by re-simulation")
    parser.add_argument("--cross-check", action=argparse.BooleanOptionalAction, default=True,
                        help="cross-check each plan from a second cold start (batch default)")
    parser.add_argument("--warm", action=argparse.BooleanOptionalAction, default=True,
                        help="also the 1-worker run with warm starts (default on)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="flexmotion-bench-batch-") as root:
        root = Path(root)
        runs = [
            measure("1 worker cold", config(args, 1, "none"), root),
            measure("2 workers cold", config(args, 2, "none"), root),
        ]
        if args.warm:
            runs.append(measure("1 worker warm", config(args, 1, "nearest"), root))
    cold, pair = runs[:2]
    print(f"\nbatch benchmark: job {args.job}, {args.grid} x {args.grid} goals within "
          f"±{args.span:g} mm of the start, mesh {args.mesh}"
          f"{' refined' if args.refine else ''}, verify {args.verify}, cross-check "
          f"{args.cross_check}, OPENBLAS_NUM_THREADS="
          f"{os.environ['OPENBLAS_NUM_THREADS']}, {os.cpu_count()} cores\n")
    print("| run | workers | moves | statuses | wall (s) | CPU (s) | moves/min | moves per "
          "CPU s | mean iterations | mean time per move (s) | warm-started | lower minimum "
          "from the cross-check |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in runs:
        print(f"| {r['label']} | {r['workers']} | {r['moves']} | {r['counts']} | "
              f"{r['wall']:.1f} | {r['cpu']:.1f} | {r['rate']:.2f} | {r['cpu_rate']:.3f} | "
              f"{r['iterations']:.1f} | "
              f"{r['solve_time']:.3f} | {r['warm']} | {r['adopted']} |")
    print(f"\nspeed-up 2 workers / 1 worker: {pair['rate'] / cold['rate']:.2f}x in wall time, "
          f"{pair['cpu_rate'] / cold['cpu_rate']:.2f}x in moves per CPU second (below 1: two "
          "workers took more CPU per move than one - their own start-up and model builds, and "
          "on a shared host the two cores' contention, which varies from hour to hour)")
    if not args.warm:
        return 0
    warm = runs[2]
    print(f"warm / cold: throughput {warm['rate'] / cold['rate']:.2f}x, mean iterations "
          f"{warm['iterations']:.1f} vs {cold['iterations']:.1f}, mean solve time "
          f"{warm['solve_time']:.3f} vs {cold['solve_time']:.3f} s")
    seeded = [k for k, r in warm["by_key"].items() if r["warm_start"]
              and r["verification"].get("warm_started", 1.0) == 1.0 and k in cold["by_key"]]
    if seeded:
        pairs = [(warm["by_key"][k], cold["by_key"][k]) for k in seeded]
        print(f"the {len(seeded)} moves solved from a seed: iterations "
              f"{statistics.mean(w['iterations'] or 0 for w, _ in pairs):.1f} warm vs "
              f"{statistics.mean(c['iterations'] or 0 for _, c in pairs):.1f} cold; time per move "
              f"{statistics.mean(w['solve_time'] for w, _ in pairs):.3f} vs "
              f"{statistics.mean(c['solve_time'] for _, c in pairs):.3f} s")
    fallbacks = sum(r["verification"].get("warm_start_failed", 0.0) == 1.0
                    for r in warm["by_key"].values())
    print(f"warm starts that did not converge and were solved cold again: {fallbacks}")
    common = set(warm["t_f"]) & set(cold["t_f"])
    if common:
        worst = max(abs(warm["t_f"][k] - cold["t_f"][k]) / cold["t_f"][k] for k in common)
        print(f"largest relative t_f difference warm vs cold over {len(common)} moves: "
              f"{worst:.2e}\n")
        print("| goal x, y (mm) | t_f cold (ms) | t_f warm (ms) | seeded | iterations cold "
              "| iterations warm |")
        print("|---|---|---|---|---|---|")
        for key in sorted(common, key=lambda k: cold["by_key"][k]["idx"]):
            c, w = cold["by_key"][key], warm["by_key"][key]
            print(f"| {1e3 * c['goal_x']:.1f}, {1e3 * c['goal_y']:.1f} | {1e3 * c['t_f']:.4f} | "
                  f"{1e3 * w['t_f']:.4f} | {'yes' if w['warm_start'] else 'no'} | "
                  f"{c['iterations']} | {w['iterations']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
