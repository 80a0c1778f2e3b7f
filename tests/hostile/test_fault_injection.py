"""SIGKILL and SIGINT at random points of ``flexmotion plan`` and ``batch``: nothing lost, no mixed
output sets, every rerun completes.

The signal times are drawn (seeded) over the length of an undisturbed run, so they land in
start-up, the solve, the verification or the writing; the assertions hold wherever they land:
after every fault ``--out`` holds the whole earlier set or the whole new one (its summary and
its trajectory agree), an interrupted run says so in one line with exit 130, and a rerun
completes and leaves no temporaries behind. Small meshes keep each run to ~2 s of CPU.
"""

from __future__ import annotations

import csv
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_cases import PLAN_TEMPLATE, TRACEBACK

# minimum energy at a fixed duration: verified on a fixed mesh (hostile_cases.TINY_PLAN)
PLAN = PLAN_TEMPLATE

BATCH = """
[moves]
kind = "list"
units = "mm"
list = [
  {start = [187.5, 108.25, 0.0], goal = [207.5, 108.25, 0.0]},
  {start = [187.5, 108.25, 0.0], goal = [187.5, 123.25, 0.0]},
]

[batch]
job = "plan"
workers = 1
cross_check = false
verify = false                # the faults are the subject here, not the plans

[mesh]
intervals = 4
degree = 6
refine = false
"""


def _start(argv, cwd: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path), "OPENBLAS_NUM_THREADS": "1",
           "MPLBACKEND": "Agg"}
    return subprocess.Popen([sys.executable, "-m", "flexmotion.cli", *map(str, argv)], cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _run(argv, cwd: Path, *, after: float | None = None, sig=signal.SIGKILL):
    """Run the command; send ``sig`` after ``after`` seconds. (code, stderr, seconds)."""
    begin = time.monotonic()
    process = _start(argv, cwd)
    if after is not None:
        try:
            process.wait(timeout=after)
        except subprocess.TimeoutExpired:  # the whole job, workers too (as a terminal does)
            os.killpg(process.pid, sig)
    _, err = process.communicate(timeout=300)
    return process.returncode, err, time.monotonic() - begin


def _plan_set(out: Path) -> tuple[float, float] | None:
    """(summary t_f, trajectory's last t) of the set in ``out``, None if there is none."""
    if not (out / "summary.json").exists():
        assert not (out / "trajectory.csv").exists(), "a trajectory without its summary"
        return None
    summary = json.loads((out / "summary.json").read_text())
    with open(out / "trajectory.csv", newline="") as handle:
        rows = [row for row in csv.reader(handle) if row and not row[0].startswith("#")]
    return summary["t_f_s"], float(rows[-1][0])


def _no_leftovers(out: Path) -> None:
    beside = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]
    inside = [p.name for p in out.rglob(".*") if p.name != ".lock"]
    assert beside == [] and inside == [], (beside, inside)


def test_plan_killed_or_interrupted_anywhere_keeps_one_whole_set(tmp_path):
    rng = random.Random(17)
    first, second = tmp_path / "first.toml", tmp_path / "second.toml"
    first.write_text(PLAN.format(goal_x=217.5, duration=0.15))
    second.write_text(PLAN.format(goal_x=207.5, duration=0.16))  # another t_f
    out = tmp_path / "out"
    code, err, length = _run(["plan", first, "--out", out, "-q"], tmp_path)
    assert code == 0, err
    old = _plan_set(out)
    assert old is not None and old[0] == pytest.approx(old[1], rel=1e-8)
    sets = {old}
    for sig in (signal.SIGKILL, signal.SIGKILL, signal.SIGINT, signal.SIGINT):
        code, err, _ = _run(["plan", second, "--out", out, "-q"], tmp_path,
                            after=rng.uniform(0.05, length), sig=sig)
        assert not TRACEBACK.search(err), err
        if sig == signal.SIGINT and code not in (0, -signal.SIGINT):
            assert code == 130 and err.strip().splitlines()[-1] == \
                "interrupted; nothing written", (code, err)
        # -SIGINT: the signal came while the interpreter had no handler of its own — before
        # it installs one at start-up or after it restores the default at shutdown (seen once
        # under load, the plan already written) — so it died of it like a SIGKILL; what
        # matters is checked below either way: one whole set, never a mix.
        now = _plan_set(out)
        assert now is not None, "the earlier plan was lost"
        assert now[0] == pytest.approx(now[1], rel=1e-8), "summary and trajectory mixed"
        assert not (out / "failed").exists()  # an interrupt is not a failure
        sets.add(now)
        assert len(sets) <= 2  # the first plan's set or the second's, nothing else
    code, err, _ = _run(["plan", second, "--out", out, "-q"], tmp_path)
    assert code == 0, err
    assert _plan_set(out) != old  # the rerun completed and replaced the set
    _no_leftovers(out)


def test_ctrl_c_while_the_command_imports_its_engine_exits_130_in_one_line(tmp_path):
    # A SIGINT during the start-up imports (NumPy, SciPy, CasADi, Matplotlib: ~1 s) ends the
    # command at once with the one line and 130 — never a half-imported extension, an
    # ImportError and C++'s abort (exit −6). Signals spread over the import phase.
    config = tmp_path / "case.toml"
    config.write_text(PLAN.format(goal_x=207.5, duration=0.16))
    out = tmp_path / "out"
    for after in (0.15, 0.25, 0.35, 0.45, 0.55, 0.65, 0.8, 0.95):
        code, err, _ = _run(["plan", config, "--out", out, "-q"], tmp_path, after=after,
                            sig=signal.SIGINT)
        assert not TRACEBACK.search(err) and "ImportError" not in err, err
        assert code == 130 and err.strip().splitlines()[-1] == \
            "interrupted; nothing written", (after, code, err)
        assert not out.exists() or _plan_set(out) is None  # nothing written


def _rows(out: Path) -> list[tuple]:
    with sqlite3.connect(out / "results.sqlite") as db:
        return db.execute("SELECT key, status, attempts, trajectory FROM moves").fetchall()


def test_batch_killed_or_interrupted_anywhere_resumes_without_loss(tmp_path):
    rng = random.Random(29)
    config = tmp_path / "batch.toml"
    config.write_text(BATCH)
    out = tmp_path / "out"
    argv = ["batch", config, "--out", out, "--no-progress", "--no-heatmap"]
    length = 12.0  # an undisturbed run of the two moves, start-up included (~2 s CPU each)
    for sig in (signal.SIGKILL, signal.SIGINT):
        code, err, _ = _run(argv, tmp_path, after=rng.uniform(0.05, length), sig=sig)
        assert not TRACEBACK.search(err), err
        if sig == signal.SIGINT:
            assert code in (0, 130), (code, err)
        if (out / "results.sqlite").exists():
            for _, _, attempts, trajectory in _rows(out):
                assert attempts <= 1, "a move was recorded twice"
                if trajectory:
                    assert (out / trajectory).is_file(), "a row names a missing file"
        _kill_orphans(out)
    code, err, _ = _run(argv, tmp_path)
    assert code == 0, err
    rows = _rows(out)
    assert len(rows) == 2 and {r[1] for r in rows} == {"solved"}
    assert all(r[2] == 1 for r in rows)  # each move solved once over all the runs
    assert all((out / r[3]).is_file() for r in rows)
    assert sorted(p.name for p in (out / "trajectories").iterdir()) == sorted(
        Path(r[3]).name for r in rows)
    _no_leftovers(out)


def _kill_orphans(out: Path) -> None:
    """Wait until no worker of a killed batch still holds ``out`` (its lock)."""
    from flexmotion.outdir import DirectoryLock

    for _ in range(300):
        try:
            with DirectoryLock(out):
                return
        except Exception:  # noqa: BLE001 - held by an orphaned worker for a moment
            time.sleep(0.1)


@pytest.mark.parametrize("after", [0.4, 0.6, 0.9])
def test_ctrl_c_while_the_command_starts_is_one_line(after, tmp_path):
    """From flexmotion.cli's first line on (the interpreter and the package's own import take
    ~0.1–0.3 s on the shared machine, and Python handles a Ctrl-C there itself)."""
    config = tmp_path / "plan.toml"
    config.write_text(PLAN.format(goal_x=217.5, duration=0.15))
    code, err, _ = _run(["check", config], tmp_path, after=after, sig=signal.SIGINT)
    assert not TRACEBACK.search(err), err
    # -SIGINT with nothing printed: the check had finished and the interpreter was shutting
    # down, its default handler restored (on an idle machine `check` ends before 0.9 s).
    assert code in (0, 130) or (code == -signal.SIGINT and not err.strip()), (code, err)
    if code == 130:
        assert err.strip().splitlines()[-1] == "interrupted; nothing written"


COMPILE = """
import casadi as ca, sys
from flexmotion.ocp import compiled
x = ca.SX.sym("x", 3)
f = ca.Function("fm_fault_probe", [x], [ca.sin(x[0]) * x[1] ** 2 + ca.exp(x[2]) * x[0]])
got = compiled.start_compile([f], compiler=sys.argv[1], flags=("-O0",)).result()
print("compiled" if got else "none")
"""


@pytest.mark.skipif(not __import__("shutil").which("gcc"), reason="no gcc: nothing is compiled")
def test_a_cache_killed_mid_compile_or_damaged_still_gives_correct_functions(tmp_path,
                                                                              monkeypatch):
    import shutil

    import casadi as ca
    import numpy as np

    from flexmotion.ocp import compiled

    gcc = shutil.which("gcc")
    cache = tmp_path / "cache"
    script = tmp_path / "compile.py"
    script.write_text(COMPILE)
    env = {**os.environ, compiled.CACHE_ENV: str(cache),
           "PYTHONPATH": os.pathsep.join(sys.path)}
    rng = random.Random(41)
    for _ in range(3):  # killed at random points of the compile (or after it)
        process = subprocess.Popen([sys.executable, str(script), gcc], env=env,
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(rng.uniform(0.05, 2.0))
        process.kill()
        process.communicate()
    def complete():
        run = subprocess.run([sys.executable, str(script), gcc], env=env, capture_output=True,
                             text=True, timeout=120)
        assert run.returncode == 0 and run.stdout.strip() == "compiled", run.stderr
        return run.stderr

    complete()  # the rerun after the kills completes
    (library,) = cache.glob(f"[!.]*{compiled.SUFFIX}")
    library.write_bytes(library.read_bytes()[:1000])  # then a disk fault truncates it
    assert "compiled again" in complete()  # detected before dlopen (no SIGBUS), rebuilt
    monkeypatch.setenv(compiled.CACHE_ENV, str(cache))
    for name, value in (("_PROCESS_DIR", []), ("_DISTRUSTED", set()), ("_SECRETS", {})):
        monkeypatch.setattr(compiled, name, value)
    x = ca.SX.sym("x", 3)
    f = ca.Function("fm_fault_probe", [x], [ca.sin(x[0]) * x[1] ** 2 + ca.exp(x[2]) * x[0]])
    (loaded,) = compiled.load_cached([f], compiled.cache_key([f], compiler=gcc, flags=("-O0",)))
    point = np.array([0.3, -1.2, 0.5])
    assert float(loaded(point)) == pytest.approx(float(f(point)), rel=1e-12)
