"""From a configuration to files: plan, sweep, and write the results atomically.

This is the library side of ``flexmotion plan`` and ``flexmotion sweep``; the CLI only
parses arguments and prints.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexmotion.errors import ConfigError, OutputError
from flexmotion.outdir import SwapIn, check_output_directory, is_leftover, remove_leftovers
from flexmotion.planning.config import LIMIT_KEYS, PlanConfig
from flexmotion.planning.diagnose import plan_with_retries
from flexmotion.planning.outputs import AtomicOutput, write_csv, write_json
from flexmotion.planning.planner import Planner, PlanResult, planner_for
from flexmotion.planning.problem import PATH_SINGULARITY_BOUND
from flexmotion.planning.table import Units, columns_from_samples, plan_samples, table_header

__all__ = [
    "SweepResult",
    "check_plan_output",
    "plan_from_config",
    "robot_and_limits",
    "setup_from_config",
    "sweep_torque_rate",
    "trajectory_table",
    "write_plan",
    "write_sweep",
]

TRAJECTORY_FILE = "trajectory.csv"
#: The controller table's sidecar: robot, limits, t_f, rate, version, columns and units.
TABLE_HEADER_FILE = "trajectory.json"
SUMMARY_FILE = "summary.json"
ANIMATION_FILE = "animation.gif"
#: A failed plan is written here, below ``--out``, never over a good result.
FAILED_DIRECTORY = "failed"


def robot_and_limits(config: PlanConfig):
    """The robot parameters and limits a configuration asks for (SI, validated)."""
    from flexmotion.robots import RobotParameters, load_parameters, reference_parameters

    options = config.robot
    if options.parameters == "reference":
        params, limits = reference_parameters()
    else:
        params, limits = load_parameters(options.parameters)
    names = list(RobotParameters.__dataclass_fields__)
    for key, _ in options.overrides:
        if key not in names:
            import difflib

            close = difflib.get_close_matches(key, names, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ConfigError(f"unknown key `robot.overrides.{key}`{hint} (valid: "
                              f"{', '.join(names)})")
    if options.overrides:
        params = params.replace(**dict(options.overrides))
    if config.limits:
        limits = limits.replace(**dict(config.limits))
    return params, limits


def setup_from_config(config: PlanConfig, *, verbose: bool = False) -> Planner:
    """The (cached) Planner of a configuration; it verifies on the table at ``output.rate_hz``."""
    params, limits = robot_and_limits(config)
    bound = config.robot.singularity_bound
    return planner_for(params, limits, modes=config.robot.modes,
                       foreshortening=config.robot.foreshortening, objective=config.objective,
                       mesh=config.mesh, solver=config.solver, verbose=verbose,
                       rate_hz=config.output.rate_hz,
                       singularity_bound=PATH_SINGULARITY_BOUND if bound is None else bound)


def plan_from_config(config: PlanConfig, *, progress: Callable[[str], None] | None = None,
                     ipopt_log: bool = False) -> PlanResult:
    """Plan and verify the move of a configuration, as ``flexmotion plan`` does.

    Retried from other quintic guesses if IPOPT fails, and a minimum-time plan cross-checked
    from a shorter guess (:func:`~flexmotion.planning.diagnose.plan_with_retries`).

    Raises
    ------
    ConfigError, WorkspaceError, SingularityError
        Bad input (the CLI's exit code 2).
    """
    planner = setup_from_config(config, verbose=ipopt_log)
    return plan_with_retries(planner, config.move, progress=progress)


def trajectory_table(result: PlanResult, *, rate_hz: float = 1000.0,
                     units: Units = "si") -> dict[str, np.ndarray]:
    """The plan as the controller table: one row per tick of ``rate_hz``, declared units.

    Ticks t_k = k/rate_hz, k = 0 … ⌈t_f·rate_hz⌉; ticks after t_f hold the final state.
    Columns (SI names; :mod:`flexmotion.planning.table` lists them with units): ``t_s``;
    platform ``x_m``, ``y_m``, ``phi_rad``, their rates and accelerations; per chain i the
    link side ``theta{i}_rad``, ``thetad{i}_rad_s``, ``thetadd{i}_rad_s2``, ``tau{i}_Nm``,
    ``taud{i}_Nm_s`` and the motor side ``motor_angle{i}_rad``, ``motor_speed{i}_rad_s``,
    ``motor_accel{i}_rad_s2``, ``motor_torque{i}_Nm``, ``motor_torque_rate{i}_Nm_s``; per
    link ``kappa{i}_1_m``, ``strain{i}``; the elastic displacement ``dx_m``, ``dy_m``,
    ``dphi_rad``. :func:`~flexmotion.planning.table.legacy_columns` gives the earlier names
    (``x_mm``, ``speed1_rpm``, …).
    """
    return _table(result, rate_hz, units)[0]


def _table(result: PlanResult, rate_hz: float, units: Units):
    return columns_from_samples(result.robot, plan_samples(result, rate_hz), units=units)


def write_plan(result: PlanResult, out: str | Path, *, rate_hz: float = 1000.0,
               figures: bool = True, animation: bool = True,
               exaggeration: float | None = None, fps: int = 20,
               progress: Callable[[str], None] | None = None, units: Units = "si",
               comparison: bool = True, report: bool = True,
               servos: tuple[str, ...] = ("ideal",)) -> list[Path]:
    """Write the controller table, the JSON summary, the figures, the report and the animation.

    Files: ``summary.json``; ``trajectory.csv`` (the controller table at ``rate_hz``,
    :func:`trajectory_table`) with its sidecar ``trajectory.json``; ``figure4a…h.png``;
    with ``comparison`` the plan against the baselines at its duration, simulated with
    the ``servos`` models (:mod:`flexmotion.report.plan_report`; ``flexmotion compare``
    adds the PD servo); with ``report`` the self-contained
    ``report.html`` (:mod:`flexmotion.report.html`); ``animation.gif``.

    A plan that failed (solve or verification) goes to ``out/failed/`` so it never replaces
    a good result in ``out``. The files are written into a hidden directory beside the
    target, which then takes the target's place whole (:class:`~flexmotion.outdir.SwapIn`):
    the target holds the whole old set or the whole new one, never a mix (old figures
    beside a new summary).

    Returns
    -------
    list of Path
        The files written.
    """
    progress = (lambda message: None) if progress is None else progress
    target = Path(out) if result.success else Path(out) / FAILED_DIRECTORY
    with SwapIn(target) as directory, AtomicOutput(directory) as output:
        names = [SUMMARY_FILE]
        write_json(output.path(SUMMARY_FILE), result.summary())
        if result.nlp_success:
            columns, described = _table(result, rate_hz, units)
            write_csv(output.path(TRAJECTORY_FILE), columns)
            write_json(output.path(TABLE_HEADER_FILE), table_header(
                result.robot, result.limits, t_f=result.t_f, rate_hz=rate_hz,
                n_rows=columns["t_s"].size, described=described, units=units,
                move=result.move))
            names += [TRAJECTORY_FILE, TABLE_HEADER_FILE]
            if figures:
                from flexmotion.report import plan_figures

                for name, figure in plan_figures.figure4(result).items():
                    figure.savefig(output.path(f"figure4{name}.png"), dpi=120)
                    plan_figures.close(figure)
                    names.append(f"figure4{name}.png")
                progress("figures written")
            if comparison and result.success:
                from flexmotion.report.plan_report import compare_and_write

                names += compare_and_write(output, result, servos=servos)
                progress("comparison with the baselines written")
            if animation:
                from flexmotion.report import animation as anim

                anim.animate_plan(result, output.path(ANIMATION_FILE),
                                  exaggeration=exaggeration, fps=fps)
                names.append(ANIMATION_FILE)
                progress("animation written")
        if report:
            from flexmotion.report.html import REPORT_FILE, build_report

            page = build_report({n: output.path(n) for n in dict.fromkeys(names)})
            output.path(REPORT_FILE).write_text(page, encoding="utf-8")
            progress("report written")
    return [target / path.name for path in output.written]


# --- the output set: checked before the solve, swapped in whole -------------------------

def check_plan_output(out: str | Path) -> Path:
    """Refuse, before any solve, an ``--out`` that cannot take a plan's output set.

    Besides :func:`~flexmotion.outdir.check_output_directory`: the directory must be new,
    empty or an earlier plan's (it holds ``summary.json``, or only ``failed/``): a plan
    replaces its whole output set, so it must not take other files with it. Leftovers of
    killed runs are removed here.

    Raises
    ------
    OutputError
    """
    path = check_output_directory(out)
    here = Path.cwd().resolve()
    if path.resolve() == here or path.resolve() in here.parents:
        raise OutputError(f"`--out` {str(out)!r} is the working directory or holds it; the "
                          "plan's set replaces the whole directory, so give a subdirectory")
    if path.is_dir():
        remove_leftovers(path.absolute())
        remove_leftovers(path.absolute() / FAILED_DIRECTORY)
        names = {p.name for p in path.iterdir() if not is_leftover(p.name)}
        if names and SUMMARY_FILE not in names and names != {FAILED_DIRECTORY}:
            shown = ", ".join(sorted(names)[:5]) + (", …" if len(names) > 5 else "")
            raise OutputError(
                f"`--out` {str(out)!r} holds files but no plan ({shown}); a plan replaces "
                "its whole output set, so give a new or empty directory (or one holding an "
                "earlier plan)"
            )
    return path


@dataclass(frozen=True)
class SweepResult:
    """t_f against the torque-rate bound ū.

    Attributes
    ----------
    torque_rate : ndarray, (n,)
        ū values (N·m/s, link side).
    t_f : ndarray, (n,)
        Durations (s); NaN where the plan failed.
    success : ndarray of bool, (n,)
    results : list of PlanResult
    """

    torque_rate: np.ndarray
    t_f: np.ndarray
    success: np.ndarray
    results: list = field(default_factory=list, repr=False)


def sweep_torque_rate(config: PlanConfig, *, low: float, high: float, count: int,
                      progress: Callable[[str], None] | None = None) -> SweepResult:
    """Plan the configuration's move for ``count`` values of ū from ``low`` to ``high``.

    One Planner (and its built Solvers) serves every point: only the control bounds change.
    Each point is planned as ``flexmotion plan`` plans (retried from other guesses if IPOPT
    fails, minimum time cross-checked from a shorter guess:
    :func:`~flexmotion.planning.diagnose.plan_with_retries`).
    """
    progress = (lambda message: None) if progress is None else progress
    _, _, high_limit = LIMIT_KEYS["torque_rate_max"]
    if not (0 < low <= high <= high_limit):
        raise ConfigError(f"torque-rate range must satisfy 0 < A ≤ B ≤ {high_limit:g} N·m/s, "
                          f"got {low!r}:{high!r}")
    planner = setup_from_config(config)
    values = np.linspace(low, high, count)
    results, t_f, ok = [], [], []
    for value in values:
        limits = planner.limits.replace(torque_rate_max=float(value))
        result = plan_with_retries(planner, config.move, limits=limits)
        results.append(result)
        ok.append(result.success)
        t_f.append(result.t_f if result.nlp_success else math.nan)
        progress(f"ū = {value:9.1f} N·m/s: t_f = {result.t_f * 1e3:.4f} ms "
                 f"({'verified' if result.success else result.failure_reason()})")
    return SweepResult(torque_rate=values, t_f=np.array(t_f), success=np.array(ok),
                       results=results)


def write_sweep(sweep: SweepResult, out: str | Path) -> list[Path]:
    """Write ``sweep.csv``, ``sweep.json`` and the plot ``sweep.png``."""
    from flexmotion.report import plan_figures

    with AtomicOutput(out) as output:
        write_csv(output.path("sweep.csv"), {
            "torque_rate_Nm_s": sweep.torque_rate, "t_f_s": sweep.t_f,
            "verified": sweep.success.astype(float)})
        write_json(output.path("sweep.json"), {
            "torque_rate_Nm_s": sweep.torque_rate, "t_f_s": sweep.t_f,
            "verified": sweep.success,
            "plans": [r.summary() for r in sweep.results]})
        figure = plan_figures.sweep_figure(sweep.torque_rate, sweep.t_f, sweep.success)
        figure.savefig(output.path("sweep.png"), dpi=120)
        plan_figures.close(figure)
    return output.written
