"""The controller table: a plan sampled on a drive's clock, with declared units.

A drive or motion controller reads one row per tick. The table is built so that it can be
streamed as it is:

- time is exactly on the rate's grid, t_k = k / rate_hz for k = 0 … K, K = ⌈t_f·rate_hz⌉;
  the ticks at or after t_f hold the final state (at rest, zero torque), so the last row is
  one whole tick, never a fraction of one;
- every column has one declared unit, from one consistent unit system (SI by default);
- link-side columns (the angle θ_i of the link at the motor shaft, its rate and acceleration,
  the link-side torque τ_i and its rate) sit beside the motor-side ones a servo drive expects
  (motor shaft angle i_g·θ_i, speed, acceleration, torque τ_i/i_g and its rate), as in
  ``docs/model.md`` §5 (rigid, backlash-free reducer of ratio i_g);
- accelerations come from the robot's equations of motion, M(q)·q̈ = J_θᵀ·τ − c − K·q − D·q̇
  (``docs/model.md`` §4), θ̈ = J_θ·q̈ + J̇_θ·q̇; the torque rate is dτ/dt of the planned τ;
- :func:`table_header` describes the table — robot, limits, t_f, rate, software version,
  every column with its unit — for the JSON sidecar written beside the CSV.

:func:`columns_from_samples` is the one place the columns are formed; the plan
(:func:`flexmotion.planning.run.trajectory_table`) and the batch per-move tables
(:mod:`flexmotion.batch.outputs`) both go through it.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass
from typing import Literal, get_args

import casadi as ca
import numpy as np

from flexmotion.errors import ConfigError
from flexmotion.planning.guess import evaluate
from flexmotion.planning.layout import StateLayout

__all__ = [
    "LEGACY_COLUMNS",
    "TABLE_FORMAT",
    "UNIT_SYSTEMS",
    "Column",
    "TableSamples",
    "columns_from_samples",
    "legacy_columns",
    "plan_samples",
    "table_header",
    "tick_times",
]

Units = Literal["si", "mm_deg"]
UNIT_SYSTEMS: tuple[str, ...] = get_args(Units)
#: Identifies the sidecar's layout (bump when columns change meaning).
TABLE_FORMAT = "flexmotion-controller-table/1"
#: A t_f within this many ticks of a grid point counts as on it (rounding of t_f·rate).
GRID_SLACK = 1e-9

#: Per unit system, each base dimension's unit name and the factor from SI.
_BASE_UNITS = {
    "si": {"m": ("m", 1.0), "rad": ("rad", 1.0), "1/m": ("1/m", 1.0)},
    "mm_deg": {"m": ("mm", 1e3), "rad": ("deg", 180.0 / math.pi), "1/m": ("1/mm", 1e-3)},
}
#: Dimensions that are the same in every system (name, factor).
_FIXED_UNITS = {"s": ("s", 1.0), "N·m": ("N·m", 1.0), "1": ("1", 1.0)}
#: Characters of a unit that cannot go into a column name, and their replacement.
_NAME_TOKENS = {"·": "", "/": "_", "^": ""}


@dataclass(frozen=True)
class Column:
    """One column of the controller table.

    Attributes
    ----------
    name : str
        CSV header, ``<quantity>_<unit>`` (e.g. ``motor_speed1_rad_s``).
    unit : str
        The unit, e.g. ``rad/s``; ``1`` for a dimensionless column.
    side : {"time", "platform", "link", "motor", "beam"}
        Where the quantity lives: the moving platform, the link side of the reducer, the
        motor shaft, or the flexible beam.
    description : str
    """

    name: str
    unit: str
    side: str
    description: str


@dataclass(frozen=True)
class TableSamples:
    """A plan's states at the table's ticks (SI, link side), before units are applied.

    Attributes
    ----------
    t : ndarray, (n,)
        The ticks k/rate_hz.
    tau, tau_rate : ndarray, (3, n)
        Link-side torque τ (N·m) and its rate dτ/dt (N·m/s); held after t_f.
    q, qd : ndarray, (nq, n)
        Generalized coordinates and rates; held after t_f.
    """

    t: np.ndarray
    tau: np.ndarray
    tau_rate: np.ndarray
    q: np.ndarray
    qd: np.ndarray


def tick_times(t_f: float, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """The ticks k/rate_hz, k = 0 … ⌈t_f·rate_hz⌉, and the plan times they read (≤ t_f).

    Returns
    -------
    ticks : ndarray, (K + 1,)
        Exactly k / rate_hz.
    plan_times : ndarray, (K + 1,)
        ``min(tick, t_f)``: a tick past t_f reads the final state (held).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"`rate_hz` must be a finite number > 0 (Hz), got {rate_hz!r}")
    if not (math.isfinite(t_f) and t_f > 0):
        raise ConfigError(f"the plan's t_f must be a finite number > 0 (s), got {t_f!r}")
    last = math.ceil(t_f * rate_hz - GRID_SLACK)
    ticks = np.arange(last + 1) / rate_hz
    return ticks, np.minimum(ticks, t_f)


def _unit(dimension: str, units: str, per_second: int = 0) -> tuple[str, float]:
    name, factor = _FIXED_UNITS.get(dimension) or _BASE_UNITS[units][dimension]
    if per_second:
        name = f"{name}/s" if per_second == 1 else f"{name}/s^{per_second}"
    return name, factor


def _name(quantity: str, unit: str) -> str:
    token = "" if unit == "1" else unit
    for old, new in _NAME_TOKENS.items():
        token = token.replace(old, new)
    return f"{quantity}_{token}" if token else quantity


#: θ̇, θ̈ functions of the robots tables were made for (dropped with the robot).
_THETA_RATES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _theta_rates(robot) -> ca.Function:
    """(θ̇, θ̈)(q, q̇, q̈) = (J_θ·q̇, J_θ·q̈ + J̇_θ·q̇) for one robot, built once."""
    cached = _THETA_RATES.get(robot)
    if cached is not None:
        return cached
    q, qd, qdd = (ca.SX.sym(n, robot.nq) for n in ("q", "qd", "qdd"))
    jac = robot.theta_jacobian(q)
    rate = ca.mtimes(jac, qd)
    acc = ca.jtimes(rate, q, qd) + ca.mtimes(jac, qdd)
    fn = ca.Function("theta_rates", [q, qd, qdd], [rate, acc], ["q", "qd", "qdd"],
                     ["thetad", "thetadd"], {"cse": True})
    _THETA_RATES[robot] = fn
    return fn


def plan_samples(result, rate_hz: float) -> TableSamples:
    """A :class:`~flexmotion.planning.PlanResult` at the ticks of ``rate_hz``.

    τ and dτ/dt are those of the τ state polynomial of each mesh interval
    (:class:`~flexmotion.planning.verify.TorqueInterpolant`), q and q̇ the solution's
    interpolant. Ticks after t_f hold the final state: q and τ at t_f, q̇ and dτ/dt zero
    (the move ends at rest).
    """
    from flexmotion.planning.verify import TorqueInterpolant

    solution = result.solution
    ticks, times = tick_times(result.t_f, rate_hz)
    tau, tau_rate = TorqueInterpolant.of(solution).sample(times)
    states = np.asarray(solution(times), dtype=float).reshape(-1, times.size)
    layout = StateLayout(nq=result.robot.nq)
    q, qd = layout.q(states), layout.qd(states).copy()
    held = ticks > result.t_f
    qd[:, held] = 0.0
    tau_rate[:, held] = 0.0
    return TableSamples(t=ticks, tau=tau, tau_rate=tau_rate, q=q, qd=qd)


def columns_from_samples(robot, samples: TableSamples, *,
                         units: Units = "si") -> tuple[dict[str, np.ndarray], list[Column]]:
    """The table's columns and their descriptions from a plan's samples.

    Parameters
    ----------
    robot : Robot3RRR
        The model the plan is for (gear ratio, kinematics, dynamics).
    samples : TableSamples
    units : {"si", "mm_deg"}
        ``"si"``: m, rad, s, N·m. ``"mm_deg"``: lengths in mm, angles in degrees (their rates
        per s and s²), curvature in 1/mm; torques in N·m either way.

    Returns
    -------
    columns : dict of str to ndarray, each (n,)
        In the order of ``described``.
    described : list of Column
    """
    if units not in UNIT_SYSTEMS:
        raise ConfigError(f"`units` must be one of {UNIT_SYSTEMS}, got {units!r}")
    q, qd, tau, tau_rate = samples.q, samples.qd, samples.tau, samples.tau_rate
    ratio = float(robot.params.gear_ratio)
    qdd = evaluate(robot.forward_dynamics, q, qd, tau)
    theta = evaluate(robot.theta, q)
    rates = _theta_rates(robot).map(q.shape[1])(q, qd, qdd)
    theta_d, theta_dd = (np.asarray(r, dtype=float) for r in rates)
    displacement = evaluate(robot.elastic_displacement, q)
    strain = evaluate(robot.root_strain, q)
    curvature = strain / (robot.params.thickness / 2.0)

    columns: dict[str, np.ndarray] = {}
    described: list[Column] = []

    def add(quantity, values, dimension, side, description, per_second=0):
        unit, factor = _unit(dimension, units, per_second)
        column = Column(_name(quantity, unit), unit, side, description)
        columns[column.name] = factor * np.asarray(values, dtype=float)
        described.append(column)

    add("t", samples.t, "s", "time", "tick k/rate_hz; ticks at or after t_f hold the final state")
    for row, (name, dimension) in enumerate((("x", "m"), ("y", "m"), ("phi", "rad"))):
        add(name, q[row], dimension, "platform", f"platform pose {name}")
        add(f"{name}d", qd[row], dimension, "platform", f"platform rate d{name}/dt", 1)
        add(f"{name}dd", qdd[row], dimension, "platform", f"platform acceleration d²{name}/dt²", 2)
    for i in range(3):
        n = i + 1
        add(f"theta{n}", theta[i], "rad", "link",
            f"link {n} angle at the motor shaft from +X (link side of the reducer)")
        add(f"thetad{n}", theta_d[i], "rad", "link", f"link {n} angular rate", 1)
        add(f"thetadd{n}", theta_dd[i], "rad", "link", f"link {n} angular acceleration", 2)
        add(f"tau{n}", tau[i], "N·m", "link", f"drive torque {n}, link side (i_g × motor torque)")
        add(f"taud{n}", tau_rate[i], "N·m", "link", f"link-side torque rate {n}", 1)
    for i in range(3):
        n = i + 1
        add(f"motor_angle{n}", ratio * theta[i], "rad", "motor",
            f"motor {n} shaft angle i_g·θ{n} (absolute, from the link angle at +X)")
        add(f"motor_speed{n}", ratio * theta_d[i], "rad", "motor", f"motor {n} speed", 1)
        add(f"motor_accel{n}", ratio * theta_dd[i], "rad", "motor",
            f"motor {n} acceleration", 2)
        add(f"motor_torque{n}", tau[i] / ratio, "N·m", "motor",
            f"motor {n} electromagnetic torque τ{n}/i_g")
        add(f"motor_torque_rate{n}", tau_rate[i] / ratio, "N·m", "motor",
            f"motor {n} torque rate", 1)
    for i in range(3):
        n = i + 1
        add(f"kappa{n}", curvature[i], "1/m", "beam", f"root curvature of active link {n}")
        add(f"strain{n}", strain[i], "1", "beam", f"root bending strain of active link {n}")
    for row, (name, dimension) in enumerate((("dx", "m"), ("dy", "m"), ("dphi", "rad"))):
        add(name, displacement[row], dimension, "platform",
            f"elastic platform displacement {name[1:]} from the link deflections")
    return columns, described


def table_header(robot, limits, *, t_f: float, rate_hz: float, n_rows: int,
                 described: list[Column], units: Units, move=None) -> dict:
    """The sidecar of a table: robot, limits, t_f, rate, version, columns and units.

    Parameters
    ----------
    robot : Robot3RRR
    limits : Limits
    t_f : float
        The plan's duration (s).
    rate_hz : float
    n_rows : int
    described : list of Column
        From :func:`columns_from_samples`, in column order.
    units : str
    move : Move, optional
        Start and goal poses.
    """
    from flexmotion import __version__
    from flexmotion.planning.config import LIMIT_KEYS

    params = robot.params
    header = {
        "format": TABLE_FORMAT,
        "flexmotion_version": __version__,
        "units": units,
        "rate_hz": float(rate_hz),
        "t_f_s": float(t_f),
        "rows": int(n_rows),
        "held_after_t_f": int(n_rows - 1 - math.floor(t_f * rate_hz + GRID_SLACK)),
        "robot": {"model": "3RRR planar parallel robot, flexible active links",
                  "modes_per_link": int(robot.modes), "rigid": bool(robot.rigid),
                  "parameters_si": {k: getattr(params, k)
                                    for k in params.__dataclass_fields__}},
        "limits": {k: {"value": getattr(limits, k), "unit": LIMIT_KEYS[k][0]}
                   for k in limits.__dataclass_fields__},
        "columns": [{"name": c.name, "unit": c.unit, "side": c.side,
                     "description": c.description} for c in described],
    }
    if move is not None:
        header["move"] = {"start_m_m_rad": list(move.start), "goal_m_m_rad": list(move.goal)}
    return header


#: Names of the trajectory CSV before the controller table (old name: new SI name, factor
#: from the new column to the old one).
LEGACY_COLUMNS: dict[str, tuple[str, float]] = {
    "t_s": ("t_s", 1.0), "x_mm": ("x_m", 1e3), "y_mm": ("y_m", 1e3),
    "phi_deg": ("phi_rad", 180.0 / math.pi), "xd_mm_s": ("xd_m_s", 1e3),
    "yd_mm_s": ("yd_m_s", 1e3),
    **{f"theta{i}_rad": (f"theta{i}_rad", 1.0) for i in (1, 2, 3)},
    **{f"speed{i}_rpm": (f"motor_speed{i}_rad_s", 30.0 / math.pi) for i in (1, 2, 3)},
    **{f"tau{i}_Nm": (f"tau{i}_Nm", 1.0) for i in (1, 2, 3)},
    **{f"kappa{i}_1_m": (f"kappa{i}_1_m", 1.0) for i in (1, 2, 3)},
    **{f"strain{i}": (f"strain{i}", 1.0) for i in (1, 2, 3)},
    "dx_mm": ("dx_m", 1e3), "dy_mm": ("dy_m", 1e3), "dphi_mrad": ("dphi_rad", 1e3),
}


def legacy_columns(table: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The columns of an SI table under the names (and units) the CSV had before."""
    missing = sorted({new for new, _ in LEGACY_COLUMNS.values()} - set(table))
    if missing:
        raise ConfigError(f"legacy columns need an SI table (units = 'si'); missing {missing}")
    return {old: factor * table[new] for old, (new, factor) in LEGACY_COLUMNS.items()}
