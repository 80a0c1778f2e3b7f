"""Every hostile or broken input of docs/hardening.md ends in one line and exit 2, in time.

Each case runs ``flexmotion`` in this process and checks: the exit code, exactly one stderr
line (``error: …``) naming what is wrong, no traceback, and nothing written where it must
not be. Cases that must be refused before any solve replace the planner by a function that
fails the test if it is called.
"""

from __future__ import annotations

import os
import sqlite3
from pathlib import Path

import pytest
from hostile_cases import TINY_BATCH, TINY_PLAN, assert_one_line, run_cli

from flexmotion import checks, outdir
from flexmotion.planning import ipopt_policy


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if a planner is built (the input had to be refused before)."""
    import flexmotion.planning as planning

    def refuse(*args, **kwargs):
        raise AssertionError("a planner was built for an input that had to be refused first")

    monkeypatch.setattr(planning, "setup_from_config", refuse)
    monkeypatch.setattr("flexmotion.batch.cli.run_batch", refuse)


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _with(section: str, body: str, base: str = TINY_PLAN) -> str:
    """``base`` with ``body`` added to ``[section]`` (a new table before the others)."""
    return f"[{section}]\n{body}\n" + base


# --- the configuration file itself ------------------------------------------------------------

@pytest.mark.parametrize("command", ["check", "plan", "batch"])
def test_a_non_utf8_byte_is_one_line(command, tmp_path, capsys, no_solve):
    path = tmp_path / "case.toml"
    path.write_bytes((TINY_BATCH if command == "batch" else TINY_PLAN).encode()
                     + b"# caf\xe9\n")
    argv = [command, path] + ([] if command == "check" else ["--out", tmp_path / "out"])
    code, _, err = run_cli(argv, capsys)
    assert_one_line(err, code, match=r"not UTF-8 text: byte 0xe9 at line \d+")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["check", "batch"])
def test_an_array_nested_5000_deep_is_refused(command, tmp_path, capsys, no_solve):
    path = _write(tmp_path, "x = " + "[" * 5000 + "]" * 5000 + "\n")
    argv = [command, path] + (["--out", tmp_path / "out"] if command == "batch" else [])
    code, _, err = run_cli(argv, capsys)
    assert_one_line(err, code, match=r"nests arrays or tables 5000 deep; at most 32")


def test_inline_tables_nested_past_the_limit_are_refused(tmp_path, capsys):
    path = _write(tmp_path, "x = " + "{a = " * 40 + "1" + "}" * 40 + "\n")
    code, _, err = run_cli(["check", path], capsys)
    assert_one_line(err, code, match="nests arrays or tables 40 deep")


def test_a_fifo_and_a_device_are_refused_without_reading(tmp_path, capsys):
    fifo = tmp_path / "config.fifo"
    os.mkfifo(fifo)  # nobody writes to it: reading would hang forever
    for path in (fifo, Path("/dev/zero"), tmp_path):
        code, _, err = run_cli(["check", path], capsys)
        assert_one_line(err, code, match="not a regular file")


def test_a_config_past_the_size_cap_is_refused(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text(TINY_PLAN + "#" * checks.MAX_CONFIG_BYTES + "\n")
    code, _, err = run_cli(["check", path], capsys)
    assert_one_line(err, code, match=rf"bytes; at most {checks.MAX_CONFIG_BYTES} bytes")


# --- values that reach the system or make runs unbounded -------------------------------------

@pytest.mark.parametrize("option, value, reason", [
    ("hsllib", '"/tmp/evil.so"', "loads a shared library"),
    ("linear_solver", '"ma27"', r"must be one of \('mumps',\)"),
    ("output_file", '"{out}/ipopt.txt"', "writes a file outside --out"),
    ("option_file_name", '"/etc/passwd"', "reads a file"),
    ("print_level", "12", "use --verbose"),
    ("file_print_level", "12", "controls output_file"),
    ("max_itr", "5", "not on the allow-list.*did you mean 'max_iter'"),
    ("tol", "-1.0", r"must be in \[1e-14, 0.1\], got -1.0"),
    ("max_iter", "1e9", "must be an integer"),
    ("mu_strategy", '"chaotic"', "must be one of"),
])
def test_ipopt_options_outside_the_allow_list_are_refused(option, value, reason, tmp_path,
                                                          capsys, no_solve):
    value = value.format(out=tmp_path)
    path = _write(tmp_path, TINY_PLAN + f"\n[solver.ipopt]\n{option} = {value}\n")
    for command in ("check", "plan"):
        argv = [command, path] + (["--out", tmp_path / "out"] if command == "plan" else [])
        code, _, err = run_cli(argv, capsys)
        assert_one_line(err, code, match=rf"`solver.ipopt.{option}`.*{reason}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]  # nothing written


def test_every_allowed_ipopt_option_is_accepted_by_ipopt():
    """The allow-list holds only options IPOPT knows, with values it accepts at the ends: a
    solve with each does not end on Invalid_Option. Options bounded by a partner (IPOPT
    requires mumps_pivtol ≤ mumps_pivtolmax and min_refinement_steps ≤ max_refinement_steps)
    are probed with the partner at its far end."""
    import casadi as ca

    partners = {"mumps_pivtolmax": {"mumps_pivtol": 0.0},
                "mumps_pivtol": {"mumps_pivtolmax": 1.0},
                "min_refinement_steps": {"max_refinement_steps": 1000},
                "max_refinement_steps": {"min_refinement_steps": 0}}
    x = ca.SX.sym("x")
    for name, rule in ipopt_policy.ALLOWED.items():
        values = rule[1:] if rule[0] in ("float", "int") else rule
        for value in values:
            options = {**partners.get(name, {}), name: value, "sb": "yes", "print_level": 0}
            probe = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2},
                              {"ipopt": options,
                               "print_time": False, "error_on_fail": False})
            probe(x0=0.0)
            status = probe.stats()["return_status"]
            assert status != "Invalid_Option", f"IPOPT refused {name} = {value!r}"


@pytest.mark.parametrize("table, reason", [
    ("mumps_pivtolmax = 1e-4", r"mumps_pivtol = 0.001 \(the planner's\) must not exceed "
     r"`solver.ipopt.mumps_pivtolmax` = 0.0001"),
    ("min_refinement_steps = 20", r"`solver.ipopt.min_refinement_steps` = 20 must not exceed "
     r"max_refinement_steps = 10 \(IPOPT's default\)"),
    ("mumps_pivtol = 0.5\nmumps_pivtolmax = 0.2", r"`solver.ipopt.mumps_pivtol` = 0.5 must "
     r"not exceed `solver.ipopt.mumps_pivtolmax` = 0.2"),
])
def test_ipopt_options_out_of_order_with_their_partner_are_refused(table, reason, tmp_path,
                                                                   capsys, no_solve):
    # Each value is within its own range; together with its partner (the user's, the
    # planner's or IPOPT's default) IPOPT would refuse it (checked below), so the check
    # refuses it first, in one line, before anything is built.
    path = _write(tmp_path, TINY_PLAN + f"\n[solver.ipopt]\n{table}\n")
    for command in ("check", "plan"):
        argv = [command, path] + (["--out", tmp_path / "out"] if command == "plan" else [])
        code, _, err = run_cli(argv, capsys)
        assert_one_line(err, code, match=reason)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case.toml"]


def test_ipopt_itself_refuses_the_pairs_out_of_order():
    """The independent side of the ordered-pair check: IPOPT ends on Invalid_Option with each
    pair reversed, and accepts them in order."""
    import casadi as ca

    x = ca.SX.sym("x")

    def status(options):
        probe = ca.nlpsol("probe", "ipopt", {"x": x, "f": (x - 1) ** 2},
                          {"ipopt": {**options, "sb": "yes", "print_level": 0},
                           "print_time": False, "error_on_fail": False})
        probe(x0=0.0)
        return probe.stats()["return_status"]

    for (low, _), (high, _) in ipopt_policy.ORDERED:
        small, large = (1e-4, 1e-3) if low.startswith("mumps") else (2, 5)
        assert status({low: large, high: small}) == "Invalid_Option", (low, high)
        assert status({low: small, high: large}) != "Invalid_Option", (low, high)


def _double_integrator(x, u, t, p):
    import casadi as ca

    return ca.vertcat(x[1], u[0])


def _double_integrator_problem():
    """Minimum time over distance 1 with |u| ≤ 1: t_f = 2 (bang-bang)."""
    from flexmotion import ocp

    return ocp.Problem(
        states=[ocp.Variable("x"), ocp.Variable("v")],
        controls=[ocp.Variable("u", lower=-1, upper=1)],
        dynamics=ocp.Explicit(_double_integrator),
        final_time=ocp.FreeTime(lower=0.1, upper=10, guess=1.5),
        initial_state={"x": 0.0, "v": 0.0}, final_state={"x": 1.0, "v": 0.0},
        objective=ocp.MinimumTime(),
    )


def test_an_ipopt_opt_in_the_working_directory_is_never_read(tmp_path, monkeypatch):
    from flexmotion import ocp

    written = tmp_path / "written_by_ipopt.txt"
    (tmp_path / "ipopt.opt").write_text(f"output_file {written}\nfile_print_level 5\n")
    monkeypatch.chdir(tmp_path)
    problem = _double_integrator_problem()
    result = ocp.Solver(problem, ocp.Mesh.uniform(4, 4), compile_derivatives="never").solve()
    assert result.success and result.final_time == pytest.approx(2.0, rel=1e-3)
    assert not written.exists()


@pytest.mark.parametrize("override, match", [
    ("gear_ratio = 1e300", r"robot.overrides.gear_ratio` = 1e\+300 is outside"),
    ("youngs_modulus = 206", r"youngs_modulus = 206.0 Pa looks like GPa.*refused"),
    ("density = 7.85", r"density = 7.85 kg/m³ looks like g/cm³.*refused"),
])
def test_out_of_range_robot_values_are_refused(override, match, tmp_path, capsys):
    path = _write(tmp_path, _with("robot.overrides", override))
    code, _, err = run_cli(["check", path], capsys)
    assert_one_line(err, code, match=match)


def test_modes_beyond_the_cap_are_refused(tmp_path, capsys):
    path = _write(tmp_path, _with("robot", "modes = 6"))
    code, _, err = run_cli(["check", path], capsys)
    assert_one_line(err, code, match=r"`robot.modes` must be an integer in \[1, 3\], got 6")


def test_a_mesh_that_cannot_fit_is_refused_with_its_estimate(tmp_path, capsys, no_solve):
    text = TINY_PLAN.replace("intervals = 6", "intervals = 200").replace("degree = 8",
                                                                          "degree = 40")
    path = _write(tmp_path, text)
    code, _, err = run_cli(["plan", path, "--out", tmp_path / "out"], capsys)
    assert_one_line(err, code, match=r"200 × 40 = 8000 points .* about 4\.\d GB, more than")
    assert not (tmp_path / "out").exists()


def test_a_goal_the_resimulation_cannot_follow_is_one_line(tmp_path, capsys):
    text = TINY_PLAN.replace("goal = [217.5, 108.25317547305482, 0.0]", "goal = [60, 34.64]")
    path = _write(tmp_path, text)
    code, _, err = run_cli(["plan", path, "--out", tmp_path / "out"], capsys)
    line = assert_one_line(err, code, expected=code)  # refused (2) or failed cleanly (1)
    assert code in (1, 2), line


# --- the output directory, checked before any solve -----------------------------------------

def _statvfs(monkeypatch, *, readonly=False, free_blocks=None):
    real = os.statvfs

    class Fake:
        def __init__(self, path):
            info = real(path)
            self.f_flag = info.f_flag | (os.ST_RDONLY if readonly else 0)
            self.f_frsize = info.f_frsize
            self.f_bavail = info.f_bavail if free_blocks is None else free_blocks

    monkeypatch.setattr(outdir.os, "statvfs", Fake)


@pytest.mark.parametrize("case, match", [
    ("existing file", "exists and is not a directory"),
    ("dangling symlink", "is a symbolic link to .*which does not exist"),
    ("read-only", "is on a read-only file system"),
    ("full disk", r"only 0.0 MB free on its disk; at least 64 MB"),
    ("under a file", "is not a directory, so"),
    ("foreign files", r"holds files but no plan \(notes.txt\)"),
    ("working directory", "is the working directory or holds it"),
])
@pytest.mark.parametrize("command", ["plan", "batch"])
def test_a_bad_out_is_refused_before_any_solve(case, match, command, tmp_path, capsys,
                                               monkeypatch, no_solve):
    config = _write(tmp_path, TINY_BATCH if command == "batch" else TINY_PLAN)
    out = tmp_path / "out"
    if case == "existing file":
        out.write_text("a file")
    elif case == "dangling symlink":
        out.symlink_to(tmp_path / "gone")
    elif case == "read-only":
        _statvfs(monkeypatch, readonly=True)
    elif case == "full disk":
        _statvfs(monkeypatch, free_blocks=0)
    elif case == "under a file":
        (tmp_path / "file").write_text("x")
        out = tmp_path / "file" / "out"
    elif command == "batch":
        pytest.skip("a batch directory may hold other files, the working directory too")
    elif case == "working directory":
        out.mkdir()
        monkeypatch.chdir(out)
        out = Path(".")
    else:
        out.mkdir()
        (out / "notes.txt").write_text("the user's own file")
    code, _, err = run_cli([command, config, "--out", out], capsys)
    assert_one_line(err, code, match=match)


# --- the batch store ------------------------------------------------------------------------

@pytest.fixture(scope="module")
def finished_batch(tmp_path_factory):
    """A finished two-move estimate batch (its directory is copied by each test)."""
    root = tmp_path_factory.mktemp("batch")
    config = root / "batch.toml"
    config.write_text(TINY_BATCH)
    from flexmotion.cli import main

    assert main(["batch", str(config), "--out", str(root / "out"), "--no-progress"]) == 0
    return config, root / "out"


def _damage(store: Path, how: str) -> None:
    data = store.read_bytes()
    if how == "truncated":
        store.write_bytes(data[: len(data) // 3])
    elif how == "garbage header":
        store.write_bytes(os.urandom(100) + data[100:])
    elif how == "garbage middle":
        store.write_bytes(data[:4096] + os.urandom(len(data) - 8192) + data[-4096:])
    elif how == "text file":
        store.write_text("results, but as text\n" * 20)
    elif how == "directory":
        store.unlink()
        store.mkdir()
    elif how == "another schema":
        store.unlink()
        with sqlite3.connect(store) as db:
            db.execute("CREATE TABLE moves (key TEXT, t_f REAL)")
            db.execute("INSERT INTO moves VALUES ('a', 1.0)")
    elif how == "emptied":
        store.write_bytes(b"")
    elif how == "deleted":
        store.unlink()


@pytest.mark.parametrize("how, match", [
    ("truncated", "is damaged or not a flexmotion results database"),
    ("garbage header", "is damaged or not a flexmotion results database"),
    ("garbage middle", "is damaged or not a flexmotion results database"),
    ("text file", "is damaged or not a flexmotion results database"),
    ("directory", "is not a file"),
    ("another schema", "is damaged or not a flexmotion results database"),
    ("emptied", r"holds 2 trajectories but its result store results.sqlite is empty"),
    ("deleted", r"holds 2 trajectories but its result store results.sqlite is missing"),
])
def test_a_damaged_or_lost_store_is_refused_and_kept(how, match, finished_batch, tmp_path,
                                                     capsys):
    import shutil

    config, source = finished_batch
    out = tmp_path / "out"
    shutil.copytree(source, out)
    for suffix in ("-wal", "-shm"):
        (out / f"results.sqlite{suffix}").unlink(missing_ok=True)
    _damage(out / "results.sqlite", how)
    before = {p: p.read_bytes() for p in (out / "trajectories").iterdir()}
    code, _, err = run_cli(["batch", config, "--out", out, "--no-progress"], capsys)
    assert_one_line(err, code, match=match)
    assert {p: p.read_bytes() for p in (out / "trajectories").iterdir()} == before


def test_a_second_batch_on_one_out_is_refused(finished_batch, tmp_path, capsys):
    import shutil

    config, source = finished_batch
    out = tmp_path / "out"
    shutil.copytree(source, out)
    with outdir.DirectoryLock(out):  # another batch holding it (the lock is per open file)
        import subprocess
        import sys

        run = subprocess.run([sys.executable, "-m", "flexmotion.cli", "batch", str(config),
                              "--out", str(out), "--no-progress"],
                             capture_output=True, text=True, timeout=120)
    assert_one_line(run.stderr, run.returncode, match=r"is in use by a batch running now "
                    rf"\(process {os.getpid()}\); one batch per output directory")
    with sqlite3.connect(out / "results.sqlite") as db:
        assert {a for (a,) in db.execute("SELECT attempts FROM moves")} == {1}


@pytest.mark.parametrize("table, match", [
    ("[batch]\nray_address = \"not an address\"", r"`batch.ray_address` must be 'auto'"),
    ('[moves]\nkind = "stations"\nunits = "mm"\nstations = [' + ", ".join(
        f"[{100 + i * 0.05:.2f}, 100.0]" for i in range(3000)) + "]",
     r"3000 stations give 4498500 moves; at most 1000000"),
])
def test_batch_inputs_are_refused(table, match, tmp_path, capsys, no_solve):
    base = TINY_BATCH
    if table.startswith("[moves]"):
        base = base[base.index("[batch]"):]
    else:
        base = base.replace("[batch]\n", "[batch]\n" + table.split("\n", 1)[1] + "\n")
        table = ""
    path = _write(tmp_path, table + "\n" + base)
    code, _, err = run_cli(["batch", path, "--out", tmp_path / "out"], capsys)
    assert_one_line(err, code, match=match)


def test_random_draws_over_an_unreachable_range_stop_early(tmp_path, capsys):
    path = _write(tmp_path, '[moves]\nkind = "random"\nunits = "mm"\ncount = 1000000\n'
                  'x = [900, 1000]\ny = [900, 1000]\n' + TINY_BATCH[TINY_BATCH.index("[batch]"):])
    code, _, err = run_cli(["batch", path, "--out", tmp_path / "out"], capsys)
    assert_one_line(err, code, match=r"found only 0 reachable pairs .* in 1000 draws")


# --- Ctrl-C that a library swallows ---------------------------------------------------------

def test_ctrl_c_inside_ipopt_is_raised_again_not_taken_for_a_failure():
    """CasADi turns a KeyboardInterrupt met inside IPOPT into a failed solve (here
    User_Requested_Stop, from the iteration callback); with the CLI's handler installed the
    solve raises it again, so no retry, back-off or failed/ output can follow."""
    import signal

    from flexmotion import ocp
    from flexmotion.errors import catch_interrupts

    problem = _double_integrator_problem()
    calls = []

    def press_ctrl_c(info):
        calls.append(info)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    previous = signal.getsignal(signal.SIGINT)
    try:
        solver = ocp.Solver(problem, ocp.Mesh.uniform(4, 4), callback=press_ctrl_c,
                            compile_derivatives="never")
        catch_interrupts()
        with pytest.raises(KeyboardInterrupt):
            solver.solve()
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(calls) == 3  # stopped where it was pressed


def test_a_swallowed_ctrl_c_ends_the_plan_with_nothing_written(tiny_plan, tmp_path, capsys,
                                                               monkeypatch):
    import signal

    import flexmotion.planning.diagnose as diagnose

    def swallowing_plan(planner, move, **kwargs):  # as a library that catches it would
        try:
            os.kill(os.getpid(), signal.SIGINT)
        except KeyboardInterrupt:
            pass
        return _FakeResult()

    monkeypatch.setattr(diagnose, "plan_with_retries", swallowing_plan)
    out = tmp_path / "out"
    code, _, err = run_cli(["plan", tiny_plan, "--out", out, "-q"], capsys)
    assert_one_line(err, code, expected=130, match="^interrupted; nothing written$")
    assert not out.exists()


class _FakeResult:
    success = nlp_success = False

    def summary_text(self):
        return ""


def test_a_plan_replaces_the_whole_earlier_set(tmp_path, capsys):
    """An earlier plan's figures and GIF do not stay beside the new summary and CSV."""
    config = _write(tmp_path, TINY_PLAN)  # verifies: writes into out/
    out = tmp_path / "out"
    out.mkdir()
    for name in ("summary.json", "trajectory.csv", "figure4a.png", "animation.gif"):
        (out / name).write_text(f"the earlier plan's {name}")
    (out / "failed").mkdir()
    (out / "failed" / "summary.json").write_text("an earlier failure")
    (tmp_path / ".out.tmp-999999-dead").mkdir()  # left by a killed run (no such process)
    code, _, err = run_cli(["plan", config, "--out", out, "-q", "--no-report"], capsys)
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "trajectory.csv",
                                                      "trajectory.json"]
    assert "earlier" not in (out / "summary.json").read_text()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out.")] == []


def test_a_batch_mesh_that_cannot_fit_is_refused(tmp_path, capsys):
    text = (TINY_BATCH.replace('job = "estimate"', 'job = "plan"')
            + "\n[mesh]\nintervals = 200\ndegree = 40\n")
    code, _, err = run_cli(["batch", _write(tmp_path, text), "--out", tmp_path / "out"], capsys)
    assert_one_line(err, code, match=r"8000 points .* about 4\.\d GB")
    assert not (tmp_path / "out" / "results.sqlite").exists()
