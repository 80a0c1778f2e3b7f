"""`flexmotion` end to end in a temporary directory: exit codes, one-line errors, outputs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from paper_configs import paper_case_config

from flexmotion.cli import EXIT_FAILED, EXIT_INPUT, EXIT_OK, main
from flexmotion.planning.outputs import read_csv
from flexmotion.planning.table import LEGACY_COLUMNS, legacy_columns

CSV_COLUMNS = ["t_s", "x_mm", "y_mm", "phi_deg", "xd_mm_s", "yd_mm_s",
               "theta1_rad", "theta2_rad", "theta3_rad", "speed1_rpm", "speed2_rpm",
               "speed3_rpm", "tau1_Nm", "tau2_Nm", "tau3_Nm", "kappa1_1_m", "kappa2_1_m",
               "kappa3_1_m", "strain1", "strain2", "strain3", "dx_mm", "dy_mm", "dphi_mrad"]
assert list(LEGACY_COLUMNS) == CSV_COLUMNS  # the earlier names stay reachable


def write_config(tmp_path: Path, **changes) -> Path:
    """The paper case on a small mesh (4 × 6, fixed), with some tables changed."""
    tables = {"mesh": {"intervals": 4, "degree": 6, "refine": False}}
    for table, values in changes.items():
        tables.setdefault(table, {}).update(values)
    return paper_case_config(tmp_path, **tables)


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def smooth_plan(tmp_path_factory):
    """A smooth fixed-time plan (minimum torque-rate effort, 100 ms) that verifies."""
    tmp_path = tmp_path_factory.mktemp("smooth")
    config = write_config(tmp_path, objective={"kind": "torque_rate", "duration": 0.1},
                          output={"animation": True, "rate_hz": 2000.0},
                          mesh={"intervals": 3, "degree": 12})
    out = tmp_path / "out"
    code = main(["plan", str(config), "--out", str(out), "--quiet"])
    return code, out


def test_plan_writes_readable_outputs(smooth_plan):
    code, out = smooth_plan
    assert code == EXIT_OK
    table = legacy_columns(read_csv(out / "trajectory.csv"))  # SI columns, earlier names
    assert list(table) == CSV_COLUMNS
    # 2 kHz over exactly 100 ms: 201 samples, from start to goal, at rest at both ends.
    assert table["t_s"].size == 201 and table["t_s"][-1] == pytest.approx(0.1, abs=1e-12)
    assert table["x_mm"][0] == pytest.approx(187.5, abs=1e-6)
    assert table["x_mm"][-1] == pytest.approx(217.5, abs=1e-6)
    assert abs(table["tau1_Nm"][-1]) < 1e-6 and abs(table["xd_mm_s"][0]) < 1e-6
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is True and summary["t_f_s"] == pytest.approx(0.1)
    for key in ("status", "mesh_history", "timings_s", "verification", "active_constraints",
                "objective", "limits", "guess"):
        assert key in summary
    assert summary["verification"]["final_pose_error_m"] < 1e-6
    from importlib.metadata import version

    import casadi

    assert summary["software"]["flexmotion"] == version("flexmotion")
    assert summary["software"]["casadi"] == casadi.__version__
    names = sorted(p.name for p in out.iterdir())
    assert names == ["animation.gif", "comparison.csv", "comparison.md",
                     "comparison_metrics.png", *[f"figure4{c}.png" for c in "abcdefgh"],
                     "figure6.png", "report.html", "summary.json", "trajectory.csv",
                     "trajectory.json"]
    assert (out / "animation.gif").read_bytes()[:6] == b"GIF89a"


def test_failed_run_does_not_overwrite_a_good_result(smooth_plan, tmp_path, capsys):
    code, out = smooth_plan
    before = (out / "summary.json").read_bytes()
    # An IPOPT budget of 3 iterations cannot converge: exit 1, written to out/failed/.
    config = write_config(tmp_path, solver={"max_iterations": 3})
    assert main(["plan", str(config), "--out", str(out), "--quiet"]) == EXIT_FAILED
    assert "failed:" in one_error_line(capsys)
    assert (out / "summary.json").read_bytes() == before
    failed = json.loads((out / "failed" / "summary.json").read_text())
    assert failed["success"] is False


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"limits": {"torque_rat_max": 1.0}}, "did you mean 'torque_rate_max'"),
        ({"move": {"units": "inch"}}, "move.units"),
        ({"move": {"goal": [600.0, 108.25, 0.0]}}, "chain"),
        ({"mesh": {"degree": "ten"}}, "mesh.degree"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, changes, fragment):
    config = write_config(tmp_path, **changes)
    assert main(["plan", str(config), "--out", str(tmp_path / "out")]) == EXIT_INPUT
    assert fragment in one_error_line(capsys)
    assert not (tmp_path / "out").exists()


def test_check_and_argument_errors(tmp_path, capsys):
    assert main(["check", str(write_config(tmp_path))]) == EXIT_OK
    assert "reachable" in capsys.readouterr().out
    assert main(["plan", str(tmp_path / "missing.toml"), "--out", "x"]) == EXIT_INPUT
    assert "cannot read" in one_error_line(capsys)
    assert main(["sweep", str(write_config(tmp_path)), "--torque-rate", "5:1",
                 "--out", "x"]) == EXIT_INPUT
    assert "A:B:N" in one_error_line(capsys)
    assert main(["frobnicate"]) == EXIT_INPUT
    one_error_line(capsys)


def test_sweep_faster_with_a_larger_torque_rate_bound(tmp_path):
    config = write_config(tmp_path, mesh={"intervals": 6, "degree": 10})
    out = tmp_path / "sweep"
    assert main(["sweep", str(config), "--torque-rate", "12000:30000:2", "--out", str(out),
                 "--quiet"]) == EXIT_OK
    table = read_csv(out / "sweep.csv")
    assert list(table["torque_rate_Nm_s"]) == [12000.0, 30000.0]
    assert all(table["verified"] == 1.0)
    # A looser torque-rate bound can only shorten the minimum time.
    assert table["t_f_s"][1] < table["t_f_s"][0]
    assert (out / "sweep.png").stat().st_size > 0


def test_batch_subcommand_runs_through_the_main_command(tmp_path, capsys):
    # The quintic-estimate job keeps this end-to-end run to seconds; the planner job has its
    # own tests in tests/batch.
    config = tmp_path / "grid.toml"
    config.write_text(
        '[moves]\nkind = "grid"\nunits = "mm"\nstart = [187.5, 108.2532]\n'
        "x = [177.5, 197.5]\ny = [98.2532, 118.2532]\nnx = 2\nny = 2\n"
        '[batch]\njob = "estimate"\nworkers = 1\n'
    )
    out = tmp_path / "out"
    assert main(["batch", str(config), "--out", str(out), "--no-progress",
                 "--no-heatmap"]) == EXIT_OK
    assert (out / "results.sqlite").exists()
    assert main(["batch", str(tmp_path / "missing.toml"), "--out", str(out)]) == EXIT_INPUT
    assert "missing.toml" in capsys.readouterr().err.strip().splitlines()[-1]


def test_version_is_the_installed_distributions(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"flexmotion {version('flexmotion')}"
