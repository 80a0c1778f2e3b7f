"""``python -m benchmarks.suite``: the published-problem suite (see docs/suite.md).

OPENBLAS_NUM_THREADS is pinned to 1 before NumPy loads. Examples::

    python -m benchmarks.suite                       # every problem: fixed, refined, floor
    python -m benchmarks.suite --fast                # the fast subset (make test runs it)
    python -m benchmarks.suite --problems goddard catmix --modes refined
    python -m benchmarks.suite --json out.json       # also write the rows
"""

from __future__ import annotations

import os

os.environ["OPENBLAS_NUM_THREADS"] = "1"  # must precede the first NumPy import

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import warnings  # noqa: E402
from dataclasses import asdict  # noqa: E402


def main(argv=None) -> int:
    from benchmarks.suite import run
    from benchmarks.suite.catalog import PROBLEMS

    parser = argparse.ArgumentParser(prog="python -m benchmarks.suite",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("--problems", nargs="+", choices=[p.name for p in PROBLEMS])
    parser.add_argument("--modes", nargs="+",
                        choices=("fixed", "refined", "floor", "floor_refined"),
                        default=["fixed", "refined", "floor", "floor_refined"])
    parser.add_argument("--fast", action="store_true", help="only the fast subset")
    parser.add_argument("--json", help="write the rows to this file")
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    specs = run.all_problems(args.problems)
    if args.fast:
        specs = [s for s in specs if s.fast]
    rows = []
    for spec in specs:
        new = run.run_problem(spec, modes=tuple(args.modes))
        rows.extend(new)
        for row in new:
            print(f"{row.problem:20s} {row.mode:8s} J={row.objective:.10g} "
                  f"err={row.error:.1e} {'ok' if row.within else 'NOT OK'} NLPs={row.nlps} "
                  f"points={row.points} it={row.iterations} cpu={row.cpu:.2f} "
                  f"wall={row.wall:.2f} {row.status}", flush=True)
    print()
    print(run.format_rows(rows))
    print()
    print(run.format_totals(run.totals(rows)))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump([asdict(r) for r in rows], handle, indent=1)
    return 0 if all(r.within for r in rows if not r.mode.startswith("floor")) else 1


if __name__ == "__main__":
    sys.exit(main())
