"""What MUMPS does inside IPOPT on the paper's move: one row per mesh and IPOPT setting.

IPOPT spends most of a refined plan in MUMPS (the factorisations and back-solves of its KKT
matrix). MUMPS reports, per call, what its analysis predicted and what the factorisation did;
this script turns that report into a table: the KKT order, the factorisations, MUMPS's own
elapsed time per factorisation, the operations the analysis estimated against those the
factorisation performed, and the pivots it delayed (a pivot the threshold test refuses in
its front is passed up to the parent front, which grows: the work beyond the estimate).

    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py            # refined paper case
    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py --fixed    # the 6 x 10 mesh only
    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py --compressed-ordering
    OPENBLAS_NUM_THREADS=1 python benchmarks/kkt.py --floor

``--compressed-ordering`` compares the planner's MUMPS settings with MUMPS's compressed
ordering (ICNTL(12) = 2: the zero-diagonal constraint rows paired with variables before the
ordering), which IPOPT's MUMPS interface leaves at 1 and offers no option for: the children
run CasADi from a folder of links to the installed package in which ``libcoinmumps`` is a
small wrapper (compiled here with the C compiler) that sets ICNTL(12) and calls the real
library. ``--floor`` times IPOPT's own parts (its timing statistics: the whole algorithm, the
KKT solves, the function evaluations) on the fixed and the refined paper case and on the next
refined move, beside the speed targets.

Each setting is planned in a fresh process (keeping freed memory, as the ``flexmotion``
command does) with the compiled-derivative cache as found; the
build + solve time is that process's CPU time beside its wall time. MUMPS's elapsed times
are wall times measured by MUMPS; IPOPT's timing statistics are CPU times (user + system).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

# benchmarks/ is a folder of the repository, not a package on the path of a script
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.planner import OTHER_MOVES, PAPER_MOVE, _built  # noqa: E402
from flexmotion.allocator import keep_freed_memory  # noqa: E402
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
    "compressed": re.compile(r"ICNTL\(12\) Ordering symmetric indef\. matrices\s*=\s*"
                             + _NUMBER),
}
#: The speed targets of the planner (CPU s of build + solve) that ``--floor`` compares with.
TARGETS = {"fixed 6 x 10": 0.25, "refined": 2.0, "next refined move": 1.5}
#: A line of IPOPT's timing statistics: CPU (user) seconds, then system and wall seconds.
_TIMER = re.compile(r"^(\S[^.\n]*)\.+:\s+([0-9.]+) \(sys:\s+([0-9.]+) wall:\s+([0-9.]+)\)",
                    re.MULTILINE)
_TIMERS = {"OverallAlgorithm": "ipopt", "PDSystemSolverTotal": "kkt_solves",
           "Function Evaluations": "evaluations"}
#: The line the child prints between the paper move and the next move (``--floor``).
_NEXT_MARK = "flexmotion-kkt: next move"


def _number(text: str) -> float:
    return float(text.replace("D", "E").replace("d", "e"))


@dataclass
class Analysis:
    """One MUMPS analysis (a new KKT structure: a new mesh) and the factorisations after it."""

    order: int
    nonzeros: int
    estimated_ops: float
    compressed: int | None = None  # ICNTL(12) as MUMPS applied it (2: compressed ordering)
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
            compressed = values.get("compressed")
            analyses.append(Analysis(order, nonzeros, values["estimated_ops"],
                                     None if compressed is None else int(compressed)))
        elif job == 2 and analyses and "ops" in values:
            analyses[-1].factorisations.append(
                {k: values[k] for k in ("ops", "seconds", "delayed", "negative") if k in values})
    return analyses


def _sizes(planner: Planner, result, move) -> dict:
    """The final NLP's free variables, constraints and inequality rows (IPOPT's KKT order
    is their sum: one slack per inequality row; fixed variables are removed)."""
    solver = _built(planner, result.solution.mesh)
    problem = planner.problem_builder.problem(move, duration=result.t_f)
    lbx, ubx, lbg, ubg = solver.transcription.bounds(problem)
    rows = np.arange(lbg.size) if solver.screen is None else np.flatnonzero(solver.screen.keep)
    return {"variables": int(np.sum(lbx != ubx)), "constraints": int(rows.size),
            "inequalities": int(np.sum(lbg[rows] != ubg[rows]))}


def parse_ipopt_timers(text: str) -> list[dict]:
    """IPOPT's timing statistics (``print_timing_statistics``), one dict per solve.

    Each holds CPU seconds (user + system) of ``ipopt`` (the whole algorithm),
    ``kkt_solves`` (the primal-dual system: MUMPS's analyses, factorisations and back-solves,
    IPOPT's inertia corrections and residuals) and ``evaluations`` (the NLP's functions and
    derivatives).
    """
    solves: list[dict] = []
    for m in _TIMER.finditer(text):
        key = _TIMERS.get(m.group(1))
        if key is None:
            continue
        if key == "ipopt":
            solves.append({})
        if solves:
            solves[-1][key] = float(m.group(2)) + float(m.group(3))
    return solves


def _plan_summary(planner: Planner, move, cpu: float, wall: float) -> dict:
    result = planner.plan(move, verify=False)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return {"t_f": result.t_f, "status": result.status, "nlp_success": result.nlp_success,
            "history": [{"points": h["points"], "iterations": h["iterations"]}
                        for h in result.mesh_history],
            "sizes": _sizes(planner, result, move), "cpu": cpu, "wall": wall}


def _child(spec: dict, summary: Path) -> None:
    """Plan in this (fresh) process, MUMPS or IPOPT printing to stdout; the summary as JSON.

    The process keeps freed memory as the ``flexmotion`` command's does
    (:mod:`flexmotion.allocator`), so MUMPS's workspaces are not faulted in afresh."""
    keep_freed_memory()
    params, limits = reference_parameters()
    cpu, wall = time.process_time(), time.perf_counter()
    planner = Planner(params, limits, mesh=MeshOptions(refine=spec["refine"]),
                      solver=SolverOptions(ipopt=tuple(spec["ipopt"].items())))
    done = _plan_summary(planner, PAPER_MOVE, cpu, wall)
    if spec.get("next"):
        print(_NEXT_MARK, flush=True)
        done["next"] = _plan_summary(planner, OTHER_MOVES[0], time.process_time(),
                                     time.perf_counter())
    summary.write_text(json.dumps(done))


#: A stand-in for ``libcoinmumps`` that sets MUMPS's ICNTL(12) (and, when asked, ICNTL(7))
#: from the environment before every call, then calls the real library. MUMPS's C structure
#: begins with sym, par, job and comm_fortran, then icntl[60] (``dmumps_c.h``, MUMPS 5).
_WRAPPER_C = r"""
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
typedef struct { int sym, par, job, comm_fortran; int icntl[60]; } head;
static void (*real)(void *);
void dmumps_c(void *id) {
  if (!real) {
    Dl_info self; char path[4096];
    dladdr((void *)dmumps_c, &self);
    snprintf(path, sizeof path, "%s", self.dli_fname);
    char *slash = strrchr(path, '/');
    if (slash) *slash = 0;
    strncat(path, "/libcoinmumps_real.so.3", sizeof path - strlen(path) - 1);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib) real = (void (*)(void *))dlsym(lib, "dmumps_c");
    if (!real) { fprintf(stderr, "kkt wrapper: no dmumps_c in %s\n", path); abort(); }
  }
  head *h = (head *)id;
  const char *icntl12 = getenv("FLEXMOTION_KKT_ICNTL12");
  const char *icntl7 = getenv("FLEXMOTION_KKT_ICNTL7");
  if (h->job != -1 && h->job != -2) {
    if (icntl12) h->icntl[11] = atoi(icntl12);
    if (icntl7) h->icntl[6] = atoi(icntl7);
  }
  real(id);
}
"""


def wrapped_casadi(folder: Path) -> Path:
    """A folder to put first on PYTHONPATH: ``casadi`` as links to the installed package,
    with ``libcoinmumps.so.3`` the wrapper above (the real library beside it, linked).

    CasADi loads its IPOPT plugin with RTLD_DEEPBIND, so a preloaded library cannot stand in
    for MUMPS; a plugin folder of its own can. Needs a C compiler (``cc`` or ``gcc``).
    """
    import casadi

    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        raise RuntimeError("--compressed-ordering needs a C compiler (cc or gcc) on PATH")
    installed = Path(casadi.__file__).resolve().parent
    real = (installed / "libcoinmumps.so.3").resolve()
    package = folder / "casadi"
    package.mkdir(parents=True)
    for entry in installed.iterdir():
        if entry.name not in ("libcoinmumps.so.3", "libcoinmumps.so"):
            (package / entry.name).symlink_to(entry)
    (package / "libcoinmumps_real.so.3").symlink_to(real)
    source = folder / "wrapper.c"
    source.write_text(_WRAPPER_C)
    subprocess.run([compiler, "-O2", "-shared", "-fPIC", str(source), "-o",
                    str(package / "libcoinmumps.so.3"), "-Wl,-soname,libcoinmumps.so.3", "-ldl"],
                   check=True, capture_output=True)
    return folder


def plan_with_report(options: dict, *, refine: bool, next_move: bool = False,
                     mumps_report: bool = True, icntl: dict | None = None) -> tuple[dict, str]:
    """(summary, printout) of a plan of the paper's move in a fresh process.

    The summary holds ``t_f``, ``status``, ``nlp_success``, ``history`` (points and IPOPT
    iterations per mesh), ``sizes`` (:func:`_sizes`) and the build + solve ``cpu`` and
    ``wall`` seconds measured in that process; with ``next_move`` also ``next``, the same of
    the first of the benchmark's other moves planned next on the same Planner. The printout
    is MUMPS's report (``mumps_report``) or IPOPT's timing statistics (otherwise). MUMPS
    prints through Fortran's unit 6, which buffers when it is not a terminal; the child runs
    unbuffered so the report is whole. ``icntl`` ({12: 2}, optionally 7) runs the child on
    :func:`wrapped_casadi` with those MUMPS controls.
    """
    ipopt = ({"mumps_print_level": 2} if mumps_report else
             {"print_timing_statistics": "yes", "print_level": 3})
    spec = {"ipopt": {**ipopt, **options}, "refine": refine, "next": next_move}
    with tempfile.TemporaryDirectory(prefix="flexmotion-kkt-") as folder:
        summary = Path(folder) / "summary.json"
        command = [sys.executable, __file__, "--child", json.dumps(spec),
                   "--summary", str(summary)]
        env = {**os.environ, "GFORTRAN_UNBUFFERED_PRECONNECTED": "y"}
        if icntl:
            wrapped = wrapped_casadi(Path(folder) / "wrapped")
            env["PYTHONPATH"] = os.pathsep.join(
                [str(wrapped)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
            for number, value in icntl.items():
                env[f"FLEXMOTION_KKT_ICNTL{int(number)}"] = str(int(value))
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


#: The MUMPS orderings compared by ``--compressed-ordering`` (label → ICNTL values).
COMPRESSED = {
    "planner (QAMD, ICNTL(12) = 1 as IPOPT sets it)": None,
    "compressed ordering, QAMD (ICNTL(12) = 2)": {12: 2},
    "compressed ordering, AMF (ICNTL(12) = 2, ICNTL(7) = 2)": {12: 2, 7: 2},
}


def _print_setting(label: str, summary: dict, text: str) -> None:
    analyses = parse_mumps_report(text)
    sizes, history = summary["sizes"], summary["history"]
    ops = sum(f["ops"] for a in analyses for f in a.factorisations)
    print(f"\n== {label}: t_f {1e3 * summary['t_f']:.7f} ms ({summary['status']}), build "
          f"+ solve {summary['cpu']:.2f} s CPU, {summary['wall']:.2f} s wall; "
          f"{sum(len(a.factorisations) for a in analyses)} factorisations for "
          f"{sum(h['iterations'] for h in history)} IPOPT iterations, {ops:.3g} operations, "
          f"ICNTL(12) as applied {sorted({a.compressed for a in analyses}, key=str)}; "
          f"final NLP {sizes['variables']} free variables, {sizes['constraints']} constraints "
          f"of which {sizes['inequalities']} inequalities")
    print("| points | IPOPT its | KKT order | factorisations | ms each (MUMPS) | "
          "operations estimated | performed | ratio | delayed pivots (of the order) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    print("\n".join(table(analyses, history)))


def floor_rows(cases: dict[str, tuple[dict, list[dict]]]) -> list[str]:
    """Markdown rows: per case (summary, its IPOPT timers), the build + solve CPU time,
    IPOPT's parts and the target."""
    rows = []
    for name, (summary, timers) in cases.items():
        parts = {key: sum(t.get(key, 0.0) for t in timers) for key in _TIMERS.values()}
        points = "/".join(str(h["points"]) for h in summary["history"])
        rows.append(f"| {name} | {points} | {len(timers)} | {summary['cpu']:.2f} | "
                    f"{parts['ipopt']:.2f} | {parts['kkt_solves']:.2f} | "
                    f"{parts['evaluations']:.2f} | {TARGETS[name]:.2f} |")
    return rows


def floor() -> None:
    fixed, fixed_text = plan_with_report({}, refine=False, mumps_report=False)
    refined, text = plan_with_report({}, refine=True, next_move=True, mumps_report=False)
    paper_text, next_text = text.split(_NEXT_MARK, 1)
    cases = {"fixed 6 x 10": (fixed, parse_ipopt_timers(fixed_text)),
             "refined": (refined, parse_ipopt_timers(paper_text)),
             "next refined move": (refined["next"], parse_ipopt_timers(next_text))}
    print("t_f: " + ", ".join(f"{name} {1e3 * summary['t_f']:.7f} ms"
                              for name, (summary, _) in cases.items()))
    print("| case | mesh points | IPOPT solves | build + solve CPU s | IPOPT CPU s | "
          "of which KKT solves | function evaluations | target s |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    print("\n".join(floor_rows(cases)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--fixed", action="store_true", help="the 6 x 10 mesh only")
    parser.add_argument("--compressed-ordering", action="store_true",
                        help="MUMPS's compressed ordering against the planner's settings")
    parser.add_argument("--floor", action="store_true",
                        help="IPOPT's own timers beside the speed targets")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    parser.add_argument("--summary", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child is not None:
        _child(json.loads(args.child), args.summary)
        return 0
    case = "6 x 10 mesh" if args.fixed else "refined to 1e-6"
    print(f"OPENBLAS_NUM_THREADS={os.environ['OPENBLAS_NUM_THREADS']}, load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; paper case, "
          f"{'and the next refined move' if args.floor else case}; each setting in a fresh "
          "process")
    if args.floor:
        floor()
        return 0
    settings = ({label: ({}, icntl) for label, icntl in COMPRESSED.items()}
                if args.compressed_ordering else
                {label: (options, None) for label, options in SETTINGS.items()})
    for label, (options, icntl) in settings.items():
        summary, text = plan_with_report(options, refine=not args.fixed, icntl=icntl)
        _print_setting(label, summary, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
