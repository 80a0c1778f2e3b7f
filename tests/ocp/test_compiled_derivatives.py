"""The per-point derivative Functions shared between meshes and scales, compiled once per
machine into a disk cache (every test has its own cache directory), and in the background."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import ocp_cases as cases
import pytest

from flexmotion import ocp
from flexmotion.errors import ConfigError
from flexmotion.ocp import compiled, derivatives
from flexmotion.ocp.library import Library
from flexmotion.ocp.solve import Guess, initial_guess
from flexmotion.ocp.transcription import transcribe

TOL = 1e-10  # IPOPT tolerance of the solves compared here


@pytest.fixture(autouse=True)
def _own_cache(tmp_path, monkeypatch):
    """A fresh disk cache and in-memory cache per test; counts the compiler launches. One
    tier (the optimised tier has a test of its own, which sets it again)."""
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.setattr(derivatives, "UPGRADE_FLAGS", None)
    monkeypatch.setattr(compiled, "_PROCESS_DIR", [])  # the fallback of the unwritable cache
    monkeypatch.setattr(compiled, "_DISTRUSTED", set())
    derivatives._COMPILED.clear()
    launches = []
    launch = compiled._launch

    def counting(command):
        launches.append(command)
        return launch(command)

    monkeypatch.setattr(compiled, "_launch", counting)
    yield launches
    derivatives._COMPILED.clear()


def _rhs(x, u, t, p):
    return ca.vertcat(x[1], p[0] * u[0] + 0.2 * ca.sin(x[0]) * x[1])


def _push(x, u, t, p):
    return u[0] * (1 + 0.1 * x[1] ** 2)


def _effort(x, u, t, p):
    return 0.5 * u[0] ** 2 + 0.1 * x[0] ** 2 * t


def _problem() -> ocp.Problem:
    # No finite bounds on x, v, u: their scales come from the guess, as does t_f's and J's.
    return ocp.Problem(
        states=[ocp.Variable("x"), ocp.Variable("v")],
        controls=[ocp.Variable("u")],
        parameters=[ocp.Variable("k", lower=0.5, upper=2.0, guess=1.0)],
        dynamics=ocp.Explicit(_rhs),
        final_time=ocp.FreeTime(lower=0.2, upper=20.0, guess=1.0),
        initial_state={"x": 0.0, "v": 1.0},
        final_state={"x": 0.0, "v": -1.0},
        path_constraints=[ocp.PathConstraint("push", _push, lower=-4.0, upper=4.0)],
        objective=ocp.Objective(lagrange=_effort),
    )


@pytest.mark.parametrize("min_work", [0, 10**12], ids=["compiled", "interpreted"])
def test_second_mesh_and_scales_reuse_the_per_point_functions_and_stay_exact(
        min_work, monkeypatch):
    # Two transcriptions with other scales (time, states, objective from another guess) and
    # another mesh: the second adds nothing to the cache of per-point derivative Functions,
    # and its structured derivatives still equal CasADi's AD of its own NLP (so the scales
    # reach the shared Functions as inputs, not as constants of the first build).
    problem = _problem()
    mesh_a = ocp.Mesh.uniform(3, 4)
    mesh_b = ocp.Mesh.from_breakpoints([0.0, 0.2, 0.7, 1.0], [5, 3, 6])
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", min_work)
    derivatives._COMPILED.clear()
    tr_a = transcribe(problem, mesh_a, guess=initial_guess(problem, mesh_a))
    cached = len(derivatives._COMPILED)
    guess_b = Guess(final_time=4.0, states=lambda t: np.vstack([3 * np.sin(t), 3 * np.cos(t)]),
                    controls=lambda t: 5 * np.cos(t))
    tr_b = transcribe(problem, mesh_b, guess=initial_guess(problem, mesh_b, guess_b))
    assert cached == 1 and len(derivatives._COMPILED) == 1
    sa, sb = tr_a.scales, tr_b.scales
    assert sa.time != pytest.approx(sb.time) and sa.objective != pytest.approx(sb.objective)
    assert not np.allclose(sa.x, sb.x)
    rng = np.random.default_rng(11)
    for tr in (tr_a, tr_b):
        w0 = rng.uniform(0.2, 1.0, tr.layout.size)
        lf0, lg0 = 0.7, rng.normal(size=tr.nlp["g"].numel())
        cases.assert_structured_derivatives_equal_ad(tr, w0, lf0, lg0)


@pytest.mark.parametrize("min_work", [0, 10**12], ids=["compiled", "interpreted"])
def test_ipopt_evaluates_the_same_rows_as_the_symbolic_nlp(min_work, monkeypatch):
    # IPOPT's g (the rows through their compiled copy when compiled) equals the symbolic
    # nlp["g"] CasADi differentiates, bit for bit, on a mesh of uneven intervals; and the
    # compiled copy is what runs when the derivatives are compiled.
    problem = _problem()
    mesh = ocp.Mesh.from_breakpoints([0.0, 0.2, 0.7, 1.0], [5, 3, 6])
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", min_work)
    derivatives._COMPILED.clear()
    tr = transcribe(problem, mesh, guess=initial_guess(problem, mesh))
    w = tr.nlp["x"]
    evaluated = ca.Function("g", [w], [tr.g_evaluated])
    symbolic = ca.Function("g", [w], [tr.nlp["g"]])
    classes = {f.name(): f.class_name() for f in evaluated.find_functions()}
    rng = np.random.default_rng(3)
    for _ in range(3):
        w0 = rng.uniform(-1.0, 1.0, tr.layout.size)
        assert np.array_equal(np.asarray(evaluated(w0)), np.asarray(symbolic(w0)))
    if min_work == 0 and derivatives.COMPILER is not None:
        assert classes["rows_pt"] == "External"
    else:
        assert "rows_pt" not in classes and tr.g_evaluated is tr.nlp["g"]


def test_compiled_and_interpreted_per_point_functions_solve_alike(monkeypatch):
    # The same NLP solved with the compiled per-point derivatives and with CasADi's virtual
    # machine (no compiler): same iterations and optimum.
    problem = _problem()
    mesh = ocp.Mesh.uniform(4, 5)
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)  # compile even this small NLP
    derivatives._COMPILED.clear()
    compiled = ocp.solve(problem, mesh, reuse=False, tolerance=1e-10)
    assert derivatives._COMPILED and all(
        e["library"].compiled for e in derivatives._COMPILED.values())
    monkeypatch.setattr(derivatives, "COMPILER", None)
    derivatives._COMPILED.clear()
    interpreted = ocp.solve(problem, mesh, reuse=False, tolerance=1e-10)
    derivatives._COMPILED.clear()
    assert compiled.success and interpreted.success
    assert compiled.iterations == interpreted.iterations
    assert compiled.objective == pytest.approx(interpreted.objective, rel=1e-10)
    assert np.allclose(compiled.x, interpreted.x, atol=1e-9)


# -- the disk cache and the background compile --------------------------------------------------
def _library() -> Library:
    (entry,) = derivatives._COMPILED.values()
    return entry["library"]


def _evaluators(tr) -> set[str]:
    """Classes of the per-point Jacobian and Hessian inside the NLP's derivative Functions:
    {"External"} when compiled code runs, {"SXFunction"} in CasADi's virtual machine."""
    found = {
        f.name(): f.class_name()
        for name in ("jac_g", "hess_lag")
        for f in tr.options[name].find_functions()
    }
    return {found["jac_pt"], found["hess_pt"]}


def _assert_exact(tr) -> None:
    rng = np.random.default_rng(5)
    w0 = rng.uniform(0.2, 1.0, tr.layout.size)
    cases.assert_structured_derivatives_equal_ad(tr, w0, 0.7, rng.normal(size=tr.nlp["g"].numel()))


def _cache_files(directory) -> list:
    """The libraries and temporaries in a cache directory (not its seal key)."""
    if not directory.is_dir():
        return []
    return sorted(p.name for p in directory.iterdir() if p.name != compiled.SECRET_NAME)


def _libraries(directory) -> list:
    return sorted(directory.glob(f"[!.]*{compiled.SUFFIX}"))


def _transcribe(problem, mesh, **options):
    return transcribe(problem, mesh, guess=initial_guess(problem, mesh), **options)


def test_a_new_process_loads_the_cached_library_without_compiling(_own_cache, tmp_path,
                                                                  monkeypatch):
    problem, cache = _problem(), tmp_path / "cache"
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    first = _transcribe(problem, ocp.Mesh.uniform(3, 4))
    assert len(_own_cache) == 1 and _evaluators(first) == {"External"}
    (name,) = _cache_files(cache)  # the library alone: no temporaries left
    assert name.endswith(compiled.SUFFIX)
    # a new process: nothing in memory, the library on disk
    derivatives._COMPILED.clear()
    second = _transcribe(problem, ocp.Mesh.from_breakpoints([0.0, 0.3, 1.0], [6, 4]))
    assert len(_own_cache) == 1 and _evaluators(second) == {"External"}
    _assert_exact(second)
    # a mesh too small to be worth compiling still takes a library that is there already;
    # "never" does not
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 10**12)
    derivatives._COMPILED.clear()
    assert _evaluators(_transcribe(problem, ocp.Mesh.uniform(2, 3))) == {"External"}
    derivatives._COMPILED.clear()
    never = _transcribe(problem, ocp.Mesh.uniform(2, 3), compile_derivatives="never")
    assert _evaluators(never) == {"SXFunction"} and len(_own_cache) == 1
    # cleared, the cache compiles again
    assert compiled.clear_disk_cache() == 1 and _cache_files(cache) == []
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    derivatives._COMPILED.clear()
    assert _evaluators(_transcribe(problem, ocp.Mesh.uniform(2, 3))) == {"External"}
    assert len(_own_cache) == 2 and _cache_files(cache) == [name]


def test_a_process_that_finds_the_quick_library_compiles_the_optimised_tier(
        _own_cache, tmp_path, monkeypatch):
    # First process: the quick tier compiled, nothing more. Second: that library loaded from
    # the cache at once; with the first mesh worth compiling the optimised tier compiled in
    # the background and taken for the next mesh once ready. Third: the optimised tier
    # loaded, no compiler. Every tier gives the virtual machine's numbers bit for bit, and
    # the derivatives stay exact.
    problem, cache = _problem(), tmp_path / "cache"
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    monkeypatch.setattr(derivatives, "UPGRADE_FLAGS", ("-Og",))
    first = _transcribe(problem, ocp.Mesh.uniform(3, 4))
    assert len(_own_cache) == 1 and _library().upgrading is None
    assert "-O0" in _own_cache[0] and len(_libraries(cache)) == 1
    quick = _library().compiled
    derivatives._COMPILED.clear()  # a new process; its first mesh is not worth compiling:
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 10**12)  # a short plan, no upgrade
    small = _transcribe(problem, ocp.Mesh.uniform(2, 3))
    library = _library()
    assert _evaluators(small) == {"External"} and library.upgrading is None
    assert len(_own_cache) == 1
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)  # then one that is: the upgrade
    second = _transcribe(problem, ocp.Mesh.from_breakpoints([0.0, 0.3, 1.0], [6, 4]))
    assert _evaluators(second) == {"External"} and library.upgrading is not None
    assert len(_own_cache) == 2 and "-Og" in _own_cache[1]
    optimised = library.upgrading.result()  # wait for it (a later mesh would not wait)
    assert optimised and len(_libraries(cache)) == 2
    third = _transcribe(problem, ocp.Mesh.uniform(4, 5))
    assert library.compiled is optimised and library.upgrading is None
    _assert_exact(third)
    derivatives._COMPILED.clear()  # a process after it: the optimised tier, no compiler
    fourth = _transcribe(problem, ocp.Mesh.uniform(2, 3))
    assert len(_own_cache) == 2 and _library().upgrading is None
    loaded = _library().compiled
    _assert_exact(fourth)
    for k, f in enumerate(_library().originals):
        args = _probe(f)
        want = np.asarray(ca.densify(f(*args)))
        for tier in (quick, optimised, loaded):
            assert np.array_equal(np.asarray(ca.densify(tier[k](*args))), want)
    assert _evaluators(first) == {"External"}


_SHORT_PROCESS = """
import os, signal, sys
sys.path.insert(0, {tests!r})
import test_compiled_derivatives as T
from flexmotion import errors, ocp
from flexmotion.ocp import derivatives
derivatives.JIT_MIN_WORK = 0
derivatives.UPGRADE_FLAGS = ("-Og",)
if {interrupted!r}:
    errors.catch_interrupts()
    try:
        os.kill(os.getpid(), signal.SIGINT)
    except KeyboardInterrupt:
        pass
T._transcribe(T._problem(), ocp.Mesh.uniform(3, 4))
(entry,) = derivatives._COMPILED.values()
assert entry["library"].upgrading is not None  # started, and the process ends at once
"""


@pytest.mark.parametrize("interrupted", [False, True], ids=["exit", "ctrl-c"])
def test_a_short_process_finishes_the_optimised_tier_at_exit(interrupted, _own_cache,
                                                             tmp_path, monkeypatch):
    # A process that starts the optimised tier and ends before gcc waits for it at exit, so
    # the tier lands once instead of being killed in every short process; after a Ctrl-C it
    # does not wait (the compile is killed, nothing half-written is left).
    cache = tmp_path / "cache"
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    _transcribe(_problem(), ocp.Mesh.uniform(3, 4))  # the quick tier, in this process
    assert len(_libraries(cache)) == 1
    script = _SHORT_PROCESS.format(tests=str(Path(__file__).parent), interrupted=interrupted)
    env = {**os.environ, compiled.CACHE_ENV: str(cache), "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                         text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert len(_libraries(cache)) == (1 if interrupted else 2)
    assert [p for p in _cache_files(cache) if p.startswith(".")] == []  # no temporaries


def test_the_cache_keeps_the_most_recently_used_libraries(_own_cache, tmp_path, monkeypatch):
    """Storing a library beyond MAX_LIBRARIES deletes the least recently used one; loading a
    library counts as a use."""
    cache = tmp_path / "cache"
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    monkeypatch.setattr(compiled, "MAX_LIBRARIES", 2)
    mesh = ocp.Mesh.uniform(3, 4)
    made = {}
    for name, problem in (("first", _problem()), ("second", cases.brachistochrone())):
        _transcribe(problem, mesh)
        (made[name],) = set(_libraries(cache)) - set(made.values())
    os.utime(made["first"], (1e9, 1e9))  # the first is older
    os.utime(made["second"], (1.5e9, 1.5e9))
    derivatives._COMPILED.clear()  # a new process loads the first: now the most recent
    assert _evaluators(_transcribe(_problem(), mesh)) == {"External"}
    assert len(_own_cache) == 2
    derivatives._COMPILED.clear()
    _transcribe(cases.bryson_denham(), mesh)  # a third library: the second goes
    assert len(_own_cache) == 3
    kept = _libraries(cache)
    assert len(kept) == 2 and made["first"] in kept and made["second"] not in kept


@pytest.mark.parametrize("damage", ["garbage", "truncated", "other functions"])
def test_a_damaged_cached_library_is_compiled_again(damage, _own_cache, tmp_path, monkeypatch):
    problem, cache = _problem(), tmp_path / "cache"
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    monkeypatch.setattr(compiled, "_WARNED", set())
    _transcribe(problem, ocp.Mesh.uniform(3, 4))
    (path,) = _libraries(cache)
    sound = path.read_bytes()
    if damage == "other functions":  # a sound library of another problem's functions
        derivatives._COMPILED.clear()
        _transcribe(cases.brachistochrone(), ocp.Mesh.uniform(3, 4))
        (other,) = (p for p in _libraries(cache) if p != path)
        bad = other.read_bytes()
    else:  # a truncated library would kill the process in dlopen (SIGBUS) unless detected
        bad = b"\x7fELF not a library" * 50 if damage == "garbage" else sound[: len(sound) // 2]
    derivatives._COMPILED.clear()  # a new process (which also unloads the library)
    gc.collect()
    # a new file under the name, as another process or a disk fault would leave it (writing
    # into the loaded file itself would pull it from under this process)
    damaged = path.with_name("damaged")
    damaged.write_bytes(bad)
    os.replace(damaged, path)
    with pytest.warns(RuntimeWarning, match="compiled again"):
        tr = _transcribe(problem, ocp.Mesh.uniform(3, 4))
    assert len(_own_cache) == (3 if damage == "other functions" else 2)
    assert _evaluators(tr) == {"External"}
    _assert_exact(tr)
    assert compiled._intact(path)


def test_an_unwritable_cache_falls_back_to_a_temporary_directory(_own_cache, tmp_path,
                                                                 monkeypatch):
    blocker = tmp_path / "a file"
    blocker.write_text("the cache directory cannot be made under a file (even as root)")
    monkeypatch.setenv(compiled.CACHE_ENV, str(blocker / "cache"))
    monkeypatch.setattr(compiled, "_WARNED", set())
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    problem, mesh = _problem(), ocp.Mesh.uniform(4, 5)
    with pytest.warns(RuntimeWarning, match="not writable"):
        solver = ocp.Solver(problem, mesh, tolerance=TOL)
    assert _evaluators(solver.transcription) == {"External"} and len(_own_cache) == 1
    result = solver.solve()
    reference = ocp.Solver(problem, mesh, tolerance=TOL, compile_derivatives="never").solve()
    assert result.success and reference.success
    assert result.iterations == reference.iterations
    assert result.objective == pytest.approx(reference.objective, rel=TOL)


def test_a_failing_compiler_leaves_the_virtual_machine(_own_cache, tmp_path, monkeypatch):
    fake = tmp_path / "fakecc"
    fake.write_text('#!/bin/sh\nif [ "$1" = --version ]; then echo "fakecc 1.0"; exit 0; fi\n'
                    'echo "fakecc: cannot compile" >&2\nexit 1\n')
    fake.chmod(0o755)
    monkeypatch.setattr(derivatives, "COMPILER", str(fake))
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", 0)
    monkeypatch.setattr(compiled, "_WARNED", set())
    problem, mesh = _problem(), ocp.Mesh.uniform(4, 5)
    with pytest.warns(RuntimeWarning, match="cannot compile"):
        solver = ocp.Solver(problem, mesh, tolerance=TOL)
    assert len(_own_cache) == 1 and _evaluators(solver.transcription) == {"SXFunction"}
    assert _cache_files(tmp_path / "cache") == []  # its temporaries removed
    result = solver.solve()
    reference = ocp.Solver(problem, mesh, tolerance=TOL, compile_derivatives="never").solve()
    assert result.success and result.objective == pytest.approx(reference.objective, rel=TOL)


def test_background_blocking_and_concurrent_compiles_give_the_same_functions(
        _own_cache, tmp_path, monkeypatch):
    _transcribe(_problem(), ocp.Mesh.uniform(3, 4), compile_derivatives="never")
    originals = _library().originals
    options = {"compiler": derivatives.COMPILER, "flags": derivatives.JIT_FLAGS}
    # two compiles of one library at once in one cache (as two processes would do)
    first, second = (compiled.start_compile(originals, **options) for _ in range(2))
    assert len(_own_cache) == 2
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path / "other"))
    blocking = compiled.start_compile(originals, **options).result()
    results = [first.result(), second.result()]
    (name,) = _cache_files(tmp_path / "cache")
    assert _cache_files(tmp_path / "other") == [name]
    for k, f in enumerate(originals):  # against the virtual machine
        assert all(_same(got[k], f, _probe(f)) for got in (blocking, *results))


def test_prefetch_on_a_small_mesh_serves_the_large_one(_own_cache, monkeypatch):
    # 12 points are not worth compiling, 40 are: the small mesh's "prefetch" starts gcc, IPOPT
    # solves the small mesh meanwhile, and the large mesh ("auto") takes the result.
    problem, small, large = _problem(), ocp.Mesh.uniform(3, 4), ocp.Mesh.uniform(8, 5)
    _transcribe(problem, small, compile_derivatives="never")
    work = _library().originals[1].n_instructions()
    threshold = work * (small.n_points + large.n_points) // 2
    monkeypatch.setattr(derivatives, "JIT_MIN_WORK", threshold)
    derivatives._COMPILED.clear()
    prefetching = ocp.Solver(problem, small, tolerance=TOL, compile_derivatives="prefetch")
    library = _library()
    assert library.pending is not None and library.compiled is None and len(_own_cache) == 1
    assert _evaluators(prefetching.transcription) == {"SXFunction"}
    coarse = prefetching.solve()
    assert coarse.success
    fine = ocp.Solver(problem, large, guess=coarse, tolerance=TOL)
    assert library.pending is None and library.compiled and len(_own_cache) == 1
    assert _evaluators(fine.transcription) == {"External"}
    _assert_exact(fine.transcription)
    reference = ocp.Solver(problem, large, guess=coarse, tolerance=TOL,
                           compile_derivatives="never")
    assert _evaluators(reference.transcription) == {"SXFunction"}
    result, expected = fine.solve(guess=coarse), reference.solve(guess=coarse)
    assert result.success and result.iterations == expected.iterations
    assert result.objective == pytest.approx(expected.objective, rel=TOL)


def test_compile_derivatives_must_be_one_of_the_choices():
    problem, mesh = _problem(), ocp.Mesh.uniform(2, 3)
    with pytest.raises(ConfigError, match="`compile_derivatives` must be one of .*'sometimes'"):
        _transcribe(problem, mesh, compile_derivatives="sometimes")


def test_a_forked_process_does_not_collect_its_parents_compile(_own_cache, tmp_path):
    # A child cannot wait for its parent's gcc (waitpid fails, and Popen would report success
    # while gcc still writes): it takes the parent's library if finished, else compiles its own.
    _transcribe(_problem(), ocp.Mesh.uniform(3, 4), compile_derivatives="never")
    originals = _library().originals
    pending = compiled.start_compile(originals, compiler=derivatives.COMPILER,
                                     flags=derivatives.JIT_FLAGS)
    args = [_probe(f) for f in originals]
    pid = os.fork()
    if pid == 0:  # the child: exit code 0 if its functions equal the virtual machine's
        code = 1
        try:
            got = pending.result()
            code = int(not all(_same(*c) for c in zip(got, originals, args, strict=True)))
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0
    got = pending.result()
    assert all(_same(g, f, a) for g, f, a in zip(got, originals, args, strict=True))
    (path,) = _libraries(tmp_path / "cache")
    assert compiled._intact(path)


def _probe(f: ca.Function) -> list[np.ndarray]:
    rng = np.random.default_rng(8)
    return [rng.uniform(-1.0, 1.0, f.sparsity_in(i).shape) for i in range(f.n_in())]


def _same(got: ca.Function, reference: ca.Function, args) -> bool:
    want = np.asarray(ca.densify(reference(*args)))
    return bool(np.allclose(np.asarray(ca.densify(got(*args))), want, rtol=1e-13, atol=1e-13))
