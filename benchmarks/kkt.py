"""What MUMPS does inside IPOPT on the paper's move: one row per mesh and IPOPT setting.

IPOPT spends most of a refined plan in MUMPS (the factorisations and back-solves of its KKT
matrix). MUMPS reports, per call, what its analysis predicted and what the factorisation did;
this script turns that report into a table: the KKT order, the factorisations, MUMPS's own
elapsed time per factorisation, the operations the analysis estimated against those the
factorisation performed, and the pivots it delayed (a pivot the threshold test refuses in
its front is passed up to the parent front, which grows: the work beyond the estimate).

    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py            # refined paper case
    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py --fixed    # the 6 x 10 mesh only

Each setting is planned in a fresh process with the compiled-derivative cache as found; the
build + solve time is that process's CPU time beside its wall time. MUMPS's elapsed times
are wall times measured by MUMPS.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

# benchmarks/ is a folder of the repository, not a package on the path of a script
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.planner import PAPER_MOVE, _built  # noqa: E402
from flexmotion.planning import MeshOptions, Planner  # noqa: E402
from flexmotion.planning.config import SolverOptions  # noqa: E402
from flexmotion.robots import reference_parameters  # noqa: E402

#: The IPOPT settings compared (added to the planner's own options).
SETTINGS = {
    "planner (pivot tolerance 1e-3)": {},
    "pivot tolerance 1e-5": {"mumps_pivtol": 1e-5},
    "constraint regularisation 1e-4 at every factorisation": {
        "perturb_always_cd": "yes", "jacobian_regularization_value": 1e-4,
        "jacobian_regularization_exponent": 0.0},
}

_CALL = re.compile(r"Entering DMUMPS \S+ from C interface with JOB, N, NNZ ="
                   r"\s+(\d+)\s+(\d+)\s+(\d+)")
_NUMBER = r"([-+0-9.]+(?:[DdEe][-+]?\d+)?)"
_FIELDS = {
    "estimated_ops": re.compile(r"RINFOG\(1\) Operations during elimination \(estim\)=\s*"
                                + _NUMBER),
    "ops": re.compile(r"\(3\) Operations in node elimination\s*=\s*" + _NUMBER),
    "seconds": re.compile(r"Elapsed time for factorization\s*=\s*" + _NUMBER),
    "delayed": re.compile(r"INFOG \(13\) Number of delayed pivots\s*=\s*" + _NUMBER),
    "negative": re.compile(r"INFOG \(12\) Number of negative pivots\s*=\s*" + _NUMBER),
}


def _number(text: str) -> float:
    return float(text.replace("D", "E").replace("d", "e"))


@dataclass
class Analysis:
    """One MUMPS analysis (a new KKT structure: a new mesh) and the factorisations after it."""

    order: int
    nonzeros: int
    estimated_ops: float
    factorisations: list[dict] = field(default_factory=list)


def parse_mumps_report(text: str) -> list[Analysis]:
    """The analyses and factorisations in MUMPS's printout (``mumps_print_level`` ≥ 2).

    Each factorisation is a dict with ``ops`` (operations in node elimination), ``seconds``
    (MUMPS's elapsed time), ``delayed`` and ``negative`` (pivots).
    """
    analyses: list[Analysis] = []
    calls = list(_CALL.finditer(text))
    for k, call in enumerate(calls):
        job, order, nonzeros = (int(g) for g in call.groups())
        body = text[call.end(): calls[k + 1].start() if k + 1 < len(calls) else len(text)]
        found = {name: pattern.search(body) for name, pattern in _FIELDS.items()}
        values = {name: _number(m.group(1)) for name, m in found.items() if m is not None}
        if job == 1 and "estimated_ops" in values:
            analyses.append(Analysis(order, nonzeros, values["estimated_ops"]))
        elif job == 2 and analyses and "ops" in values:
            analyses[-1].factorisations.append(
                {k: values[k] for k in ("ops", "seconds", "delayed", "negative") if k in values})
    return analyses


def _sizes(planner: Planner, result) -> dict:
    """The final NLP's free variables, constraints and inequality rows (IPOPT's KKT order
    is their sum: one slack per inequality row; fixed variables are removed)."""
    solver = _built(planner, result.solution.mesh)
    problem = planner.problem_builder.problem(PAPER_MOVE, duration=result.t_f)
    lbx, ubx, lbg, ubg = solver.transcription.bounds(problem)
    rows = np.arange(lbg.size) if solver.screen is None else np.flatnonzero(solver.screen.keep)
    return {"variables": int(np.sum(lbx != ubx)), "constraints": int(rows.size),
            "inequalities": int(np.sum(lbg[rows] != ubg[rows]))}


def _child(options: dict, refine: bool, summary: Path) -> None:
    """Plan in this (fresh) process, MUMPS printing to stdout; the summary as JSON."""
    params, limits = reference_parameters()
    ipopt = {"mumps_print_level": 2, **options}
    cpu, wall = time.process_time(), time.perf_counter()
    planner = Planner(params, limits, mesh=MeshOptions(refine=refine),
                      solver=SolverOptions(ipopt=tuple(ipopt.items())))
    result = planner.plan(PAPER_MOVE, verify=False)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    summary.write_text(json.dumps({
        "t_f": result.t_f, "status": result.status, "nlp_success": result.nlp_success,
        "history": [{"points": h["points"], "iterations": h["iterations"]}
                    for h in result.mesh_history],
        "sizes": _sizes(planner, result), "cpu": cpu, "wall": wall}))


def plan_with_report(options: dict, *, refine: bool) -> tuple[dict, str]:
    """(summary, MUMPS's printout) of a plan of the paper's move in a fresh process.

    The summary holds ``t_f``, ``status``, ``nlp_success``, ``history`` (points and IPOPT
    iterations per mesh), ``sizes`` (:func:`_sizes`) and the build + solve ``cpu`` and
    ``wall`` seconds measured in that process. MUMPS prints through Fortran's unit 6, which
    buffers when it is not a terminal; the child runs unbuffered so the report is whole.
    """
    with tempfile.TemporaryDirectory(prefix="flexmotion-kkt-") as folder:
        summary = Path(folder) / "summary.json"
        command = [sys.executable, __file__, "--child", json.dumps(options),
                   "--summary", str(summary)] + ([] if refine else ["--fixed"])
        env = {**os.environ, "GFORTRAN_UNBUFFERED_PRECONNECTED": "y"}
        done = subprocess.run(command, capture_output=True, env=env, check=False)
        if done.returncode != 0:
            raise RuntimeError(f"the plan failed: {done.stderr.decode(errors='replace')[-2000:]}")
        return json.loads(summary.read_text()), done.stdout.decode("utf-8", errors="replace")


def table(analyses: list[Analysis], history: list[dict]) -> list[str]:
    """Markdown rows, one per analysis (mesh), with the plan's mesh history beside it."""
    rows = []
    for k, analysis in enumerate(analyses):
        facts = analysis.factorisations
        if not facts:
            continue
        n = len(facts)
        ops = sum(f["ops"] for f in facts) / n
        delayed = sum(f.get("delayed", 0.0) for f in facts) / n
        ms = 1e3 * sum(f["seconds"] for f in facts) / n
        points = history[k]["points"] if k < len(history) else ""
        its = history[k]["iterations"] if k < len(history) else ""
        ratio = ops / analysis.estimated_ops
        rows.append(f"| {points} | {its} | {analysis.order} | {n} | {ms:.1f} | "
                    f"{analysis.estimated_ops:.3g} | {ops:.3g} | {ratio:.2f} | "
                    f"{delayed:.0f} ({100 * delayed / analysis.order:.0f} %) |")
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fixed", action="store_true", help="the 6 x 10 mesh only")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--summary", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        _child(json.loads(args.child), not args.fixed, args.summary)
        return 0
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; paper case, "
          f"{'6 x 10 mesh' if args.fixed else 'refined to 1e-6'}; each setting in a fresh "
          "process")
    for label, options in SETTINGS.items():
        summary, text = plan_with_report(options, refine=not args.fixed)
        analyses = parse_mumps_report(text)
        sizes, history = summary["sizes"], summary["history"]
        print(f"\n== {label}: t_f {1e3 * summary['t_f']:.7f} ms ({summary['status']}), build "
              f"+ solve {summary['cpu']:.2f} s CPU, {summary['wall']:.2f} s wall; "
              f"{sum(len(a.factorisations) for a in analyses)} factorisations for "
              f"{sum(h['iterations'] for h in history)} IPOPT iterations; final NLP "
              f"{sizes['variables']} free variables, {sizes['constraints']} constraints of "
              f"which {sizes['inequalities']} inequalities")
        print("| points | IPOPT its | KKT order | factorisations | ms each (MUMPS) | "
              "operations estimated | performed | ratio | delayed pivots (of the order) |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        print("\n".join(table(analyses, history)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
