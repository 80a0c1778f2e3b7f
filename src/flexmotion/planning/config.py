"""The plan configuration: a TOML file read into frozen dataclasses, every key validated.

A configuration has the tables ``[robot]``, ``[move]``, ``[limits]``, ``[objective]``,
``[mesh]``, ``[solver]``, ``[output]`` and ``[robust]`` (its options in
:mod:`flexmotion.planning.robust_config`); every table and every key is optional except the
move. Unknown keys, wrong types, NaN or infinite numbers, out-of-range values and unknown
units raise :class:`~flexmotion.errors.ConfigError` with a message that names the key (as a
dotted path), shows the value and says what would be valid. The reference of every key is in
``docs/planning.md``.

Units: the move's poses are stated in ``mm`` or ``m`` by ``move.units`` and the platform
angle in ``deg`` or ``rad`` by ``move.angle_units``; everything else is SI and named with its
unit in the docs. Inside flexmotion everything is SI.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from numbers import Real
from pathlib import Path
from typing import Any, Literal, get_args

from flexmotion import checks
from flexmotion.errors import ConfigError
from flexmotion.planning.ipopt_policy import check_ipopt_options
from flexmotion.planning.robust_config import RobustOptions, parse_robust

__all__ = [
    "LIMIT_KEYS",
    "OBJECTIVES",
    "MeshOptions",
    "Move",
    "ObjectiveOptions",
    "OutputOptions",
    "PlanConfig",
    "RobotOptions",
    "RobustOptions",
    "SolverOptions",
    "load_config",
    "parse_config",
]

ObjectiveKind = Literal["minimum_time", "energy", "torque_rate", "vibration", "weighted"]
OBJECTIVES: tuple[str, ...] = get_args(ObjectiveKind)
#: Objectives that need a fixed duration (they would otherwise stretch the move forever).
FIXED_TIME_OBJECTIVES = ("energy", "torque_rate", "vibration")
WEIGHT_KEYS = ("time", "energy", "torque_rate", "vibration")
#: Default torque-rate regularisation of minimum-time plans (ObjectiveOptions.smoothing): on
#: the paper's case it costs +0.35 % of t_f and makes refinement to 1e-6 converge.
DEFAULT_SMOOTHING = 0.01

LENGTH_UNITS = {"mm": 1e-3, "m": 1.0}
ANGLE_UNITS = {"deg": math.pi / 180.0, "rad": 1.0}
#: Under ``units = "mm"``, a move whose x and y all lie below this (mm) is metres given by
#: mistake (:func:`_check_metres_as_mm`); under ``"m"``, poses beyond ``POSE_SLIP_M`` are mm.
METRES_AS_MM = 1.0
POSE_SLIP_M = 10.0

#: Most flexible coordinates per link a plan may use. Measured on the paper's move, 6 × 10
#: mesh without refinement: the first NLP solve takes 1.5 s at 1 mode and 10 s at 3, the
#: whole plan 9 s and 88 s; 6 modes ran for more than 7 minutes without a result (each
#: mode adds 6 states to every collocation point).
MAX_MODES = 3

#: Limit keys (names of :class:`flexmotion.robots.Limits`), their SI unit and valid range
#: ``(low, high)``, both exclusive of zero; the ranges catch unit slips (mm for m, MPa for Pa).
LIMIT_KEYS: dict[str, tuple[str, float, float]] = {
    "torque_max": ("N·m (link side)", 1e-3, 1e5),
    "gamma0": ("N·m/rpm (link side per motor rpm)", 0.0, 1e3),
    "n0": ("rpm (motor)", 0.0, 1e5),
    "speed_max_rpm": ("rpm (motor)", 1.0, 1e5),
    "torque_rate_max": ("N·m/s (link side)", 1e-3, 1e9),
    "stress_max": ("Pa", 1e3, 1e11),
    "dx_max": ("m", 1e-7, 0.1),
    "dy_max": ("m", 1e-7, 0.1),
}


# --------------------------------------------------------------------------------------------
# Option dataclasses
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Move:
    """A rest-to-rest move between two platform poses, SI.

    Attributes
    ----------
    start, goal : tuple of 3 float
        Platform poses η = (x, y, φ) in (m, m, rad).
    """

    start: tuple[float, float, float]
    goal: tuple[float, float, float]

    def __post_init__(self) -> None:
        for name in ("start", "goal"):
            given = getattr(self, name)
            try:  # a string, None or nested list would raise TypeError/ValueError here
                if isinstance(given, str):
                    raise TypeError
                value = tuple(float(v) for v in given)
            except (TypeError, ValueError):
                raise ConfigError(
                    f"`{name}` must be 3 finite numbers (x m, y m, φ rad), got {given!r}"
                ) from None
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ConfigError(
                    f"`{name}` must be 3 finite numbers (x m, y m, φ rad), got {value!r}"
                )
            object.__setattr__(self, name, value)

    @property
    def distance(self) -> float:
        """Straight-line distance of the platform centre (m)."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])


@dataclass(frozen=True)
class ObjectiveOptions:
    """Which cost to minimise.

    Attributes
    ----------
    kind : {"minimum_time", "energy", "torque_rate", "vibration", "weighted"}
        ``minimum_time``: J = t_f (paper eq. 26). ``energy``: ∫ Σ (τ_i/τ_max)² dt (copper
        losses). ``torque_rate``: ∫ Σ (u_i/ū)² dt. ``vibration``: ∫ Σ (m_i/m_max)² dt, m the
        root curvatures. The three integral costs are fixed-time problems and need
        ``duration``. ``weighted``: Σ weights[k] · J_k over the four (free time when the
        ``time`` weight is > 0, otherwise fixed and ``duration`` is needed).
    duration : float or None
        Fixed move duration (s) for the fixed-time objectives.
    weights : tuple of (str, float)
        Weights of ``time`` (1/s), ``energy``, ``torque_rate``, ``vibration`` (1/s) for
        ``weighted``.
    smoothing : float or None
        ``minimum_time`` only: weight ε of the torque-rate regularisation,
        J = t_f + ε ∫ Σ (u_i/ū_ref)² dt with ū_ref = 2·10⁴ N·m/s (a fixed reference, so a
        ū sweep keeps one NLP). The pure minimum-time torque rate chatters between ±ū (the
        third-order Δη constraints); ε > 0 makes it continuous so that mesh refinement
        converges (docs/planning.md, "Refinement"). None: ``DEFAULT_SMOOTHING`` for
        ``minimum_time``; 0 gives the pure minimum-time problem of paper eq. (26).
    """

    kind: ObjectiveKind = "minimum_time"
    duration: float | None = None
    weights: tuple[tuple[str, float], ...] = ()
    smoothing: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in OBJECTIVES:
            raise ConfigError(f"objective `kind` must be one of {OBJECTIVES}, got {self.kind!r}")
        for key, value in self.weights:
            if isinstance(value, bool) or not isinstance(value, Real):
                raise ConfigError(f"objective weight {key!r} must be a number, got {value!r}")
            if key not in WEIGHT_KEYS:
                raise ConfigError(f"objective weight {key!r} unknown; valid: {WEIGHT_KEYS}")
            if not (math.isfinite(value) and value >= 0):
                raise ConfigError(f"objective weight {key!r} must be finite ≥ 0, got {value!r}")
        if self.smoothing is not None:
            if (isinstance(self.smoothing, bool) or not isinstance(self.smoothing, Real)
                    or not (math.isfinite(self.smoothing) and 0 <= self.smoothing <= 1)):
                raise ConfigError(f"objective `smoothing` must be a number in [0, 1], got "
                                  f"{self.smoothing!r}")
            if self.kind != "minimum_time" and self.smoothing > 0:
                raise ConfigError(
                    f"objective `smoothing` regularises kind = 'minimum_time' only, got kind = "
                    f"{self.kind!r} (use the 'torque_rate' weight of 'weighted' instead)"
                )
        if self.kind == "weighted" and not any(v > 0 for _, v in self.weights):
            raise ConfigError("objective `weights` needs at least one weight > 0 for 'weighted'")
        if self.duration is not None and (isinstance(self.duration, bool)
                                          or not isinstance(self.duration, Real)):
            raise ConfigError(f"objective `duration` must be a number of seconds or None, got "
                              f"{self.duration!r}")
        if self.fixed_time:
            if self.duration is None or not (math.isfinite(self.duration) and self.duration > 0):
                raise ConfigError(
                    f"objective {self.kind!r} is a fixed-time problem: `duration` must be a "
                    f"number > 0 s, got {self.duration!r}"
                )

    @property
    def fixed_time(self) -> bool:
        """True when the final time is fixed to ``duration``."""
        if self.kind in FIXED_TIME_OBJECTIVES:
            return True
        return self.kind == "weighted" and dict(self.weights).get("time", 0.0) <= 0.0

    @property
    def torque_rate_smoothing(self) -> float:
        """The regularisation weight ε in effect (0 for other kinds than minimum_time)."""
        if self.kind != "minimum_time":
            return 0.0
        return DEFAULT_SMOOTHING if self.smoothing is None else float(self.smoothing)

    def weight(self, key: str) -> float:
        """The weight of cost ``key`` (the kind itself has weight 1 unless weighted)."""
        if self.kind == "weighted":
            return float(dict(self.weights).get(key, 0.0))
        own = {"minimum_time": "time"}.get(self.kind, self.kind)
        return 1.0 if key == own else 0.0


@dataclass(frozen=True)
class MeshOptions:
    """Collocation mesh and its refinement.

    Attributes
    ----------
    intervals, degree : int
        Initial mesh: ``intervals`` equal intervals of ``degree`` LGR points (the paper's
        6 × 10).
    tolerance : float
        Mesh accuracy target for refinement, the paper's 1e-6: the relative error of the
        robot's equations of motion between the nodes (GPOPS-II scaling, 1 + max |x| per
        state and interval; :mod:`flexmotion.planning.accuracy`).
    path_tolerance : float
        Refinement also stops a limit from bulging past its bound between nodes by more than
        this fraction of it (the verification allows 1 %; back-off handles the rest).
    refine : bool
        Refine the mesh until both tolerances hold (:mod:`flexmotion.ocp.refine`).
    max_iterations : int
        Cap on mesh-refinement iterations.
    """

    intervals: int = 6
    degree: int = 10
    tolerance: float = 1e-6
    path_tolerance: float = 1e-4
    refine: bool = True
    max_iterations: int = 10

    def __post_init__(self) -> None:
        checks.integer(self.intervals, "mesh.intervals", 1, 200)
        checks.integer(self.degree, "mesh.degree", 2, 40)
        checks.integer(self.max_iterations, "mesh.max_iterations", 0, 50)
        checks.in_range(self.tolerance, "mesh.tolerance", 1e-12, 1e-1, "")
        checks.in_range(self.path_tolerance, "mesh.path_tolerance", 1e-12, 1e-1, "")


@dataclass(frozen=True)
class SolverOptions:
    """IPOPT settings.

    Attributes
    ----------
    max_iterations : int
        IPOPT iteration cap per solve (the paper used 2000).
    tolerance : float
        IPOPT ``tol``.
    ipopt : tuple of (str, value)
        Further IPOPT options passed through unchanged. From a configuration file only the
        algorithmic options of :data:`flexmotion.planning.ipopt_policy.ALLOWED` are
        accepted; made in Python, anything (explicitly).
    """

    max_iterations: int = 2000
    tolerance: float = 1e-8
    ipopt: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        checks.integer(self.max_iterations, "solver.max_iterations", 1, 100000)
        checks.in_range(self.tolerance, "solver.tolerance", 1e-14, 1e-2, "")


@dataclass(frozen=True)
class OutputOptions:
    """What ``flexmotion plan`` writes.

    Attributes
    ----------
    rate_hz : float
        Sample rate of the trajectory CSV (controller rate), Hz.
    figures, animation : bool
        Write the Figure-4 plots (PNG) and the GIF animation.
    exaggeration : float or None
        Deflection scale factor of the animation; None picks one so the largest tip
        deflection shows as 10 % of a link length.
    fps : int
        Animation frames per second (the motion is slowed down to fit).
    """

    rate_hz: float = 1000.0
    figures: bool = True
    animation: bool = True
    exaggeration: float | None = None
    fps: int = 20

    def __post_init__(self) -> None:
        checks.in_range(self.rate_hz, "output.rate_hz", 1.0, 1e6, "Hz")
        checks.integer(self.fps, "output.fps", 1, 100)
        if self.exaggeration is not None:
            checks.in_range(self.exaggeration, "output.exaggeration", 1.0, 1e6, "")


@dataclass(frozen=True)
class RobotOptions:
    """Which robot model to build.

    Attributes
    ----------
    parameters : str
        ``"reference"`` for the shipped parameter set (docs/model.md §6) or the path of a TOML
        file of :class:`flexmotion.robots.RobotParameters` fields (SI).
    overrides : tuple of (str, float)
        Parameter fields to change from that set (SI).
    modes : int
        Flexible coordinates per link (1 … ``MAX_MODES``; the reference is 1).
    foreshortening : bool
        Model the foreshortening of the inextensible active links (docs/model.md §9).
    singularity_bound : float or None
        Lower bound of the singularity measure along the whole move, 0 … the default
        ``PATH_SINGULARITY_BOUND`` of :mod:`flexmotion.planning.problem` (None: the
        default; 0: no path constraint). Higher bounds are refused: the end poses are
        accepted down to a measure the default keeps feasible, a higher bound would make
        some accepted end poses infeasible.
    """

    parameters: str = "reference"
    overrides: tuple[tuple[str, float], ...] = ()
    modes: int = 1
    foreshortening: bool = False
    singularity_bound: float | None = None

    def __post_init__(self) -> None:
        checks.integer(self.modes, "robot.modes", 1, MAX_MODES)
        checks.boolean(self.foreshortening, "robot.foreshortening")
        if self.singularity_bound is not None:
            from flexmotion.planning.problem import PATH_SINGULARITY_BOUND

            checks.in_range(self.singularity_bound, "robot.singularity_bound", 0.0,
                            PATH_SINGULARITY_BOUND, "(singularity measure; 0: off)")


@dataclass(frozen=True)
class PlanConfig:
    """Everything ``flexmotion plan`` needs, validated, SI.

    Attributes
    ----------
    move : Move
    robot : RobotOptions
    limits : tuple of (str, float)
        Limit fields to change from the robot's reference limits (SI, names of
        :data:`LIMIT_KEYS`).
    objective, mesh, solver, output : option dataclasses
    robust : RobustOptions or None
        Present when the configuration has a ``[robust]`` table.
    source : str
        Where the configuration came from (file path or ``"<dict>"``).
    """

    move: Move
    robot: RobotOptions = field(default_factory=RobotOptions)
    limits: tuple[tuple[str, float], ...] = ()
    objective: ObjectiveOptions = field(default_factory=ObjectiveOptions)
    mesh: MeshOptions = field(default_factory=MeshOptions)
    solver: SolverOptions = field(default_factory=SolverOptions)
    output: OutputOptions = field(default_factory=OutputOptions)
    robust: RobustOptions | None = None
    source: str = "<dict>"


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _pose(value: Any, key: str, length: float, angle: float) -> tuple[float, float, float]:
    """A pose [x, y] or [x, y, φ] in the stated units → SI (m, m, rad)."""
    if not isinstance(value, list | tuple) or len(value) not in (2, 3):
        raise ConfigError(f"`{key}` must be a list [x, y] or [x, y, phi], got {value!r}")
    numbers = [checks.number(v, f"{key}[{i}]") for i, v in enumerate(value)]
    phi = numbers[2] if len(numbers) == 3 else 0.0
    return (numbers[0] * length, numbers[1] * length, phi * angle)


# --------------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------------

TOP_KEYS = ("robot", "move", "limits", "objective", "mesh", "solver", "output", "robust")


def parse_config(data: Mapping[str, Any], *, source: str = "<dict>",
                 base: Path | None = None) -> PlanConfig:
    """Validate a configuration mapping (the parsed TOML) into a :class:`PlanConfig`.

    Parameters
    ----------
    data : mapping
        The configuration tables.
    source : str
        Named in messages and kept in the result.
    base : Path, optional
        Directory that relative paths (``robot.parameters``) are resolved against.

    Raises
    ------
    ConfigError
        On the first bad key, naming it, its value and what is valid.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"a configuration must be a mapping of tables, got {type(data)}")
    checks.check_keys(data, TOP_KEYS, "")
    if "move" not in data:
        raise ConfigError("the table [move] is required (start, goal, units)")
    return PlanConfig(
        move=_parse_move(checks.table(data, "move")),
        robot=_parse_robot(checks.table(data, "robot"), base),
        limits=_parse_limits(checks.table(data, "limits")),
        objective=_parse_objective(checks.table(data, "objective")),
        mesh=_parse_mesh(checks.table(data, "mesh")),
        solver=_parse_solver(checks.table(data, "solver")),
        output=_parse_output(checks.table(data, "output")),
        robust=parse_robust(checks.table(data, "robust")) if "robust" in data else None,
        source=source,
    )


def load_config(path: str | Path) -> PlanConfig:
    """Read and validate a TOML plan configuration.

    Raises
    ------
    ConfigError
        When the file is missing, is not valid TOML, or any key is bad.
    """
    path = Path(path)
    data = checks.read_toml(path, "configuration")
    try:
        return parse_config(data, source=str(path), base=path.parent)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def _parse_move(table: Mapping[str, Any]) -> Move:
    checks.check_keys(table, ("units", "angle_units", "start", "goal"), "move")
    for key in ("units", "start", "goal"):
        if key not in table:
            raise ConfigError(
                f"`move.{key}` is required (move.units = 'mm' or 'm' states the pose unit)"
            )
    length = LENGTH_UNITS[checks.choice(table["units"], "move.units", LENGTH_UNITS)]
    angle = ANGLE_UNITS[checks.choice(table.get("angle_units", "deg"), "move.angle_units",
                                ANGLE_UNITS)]
    start = _pose(table["start"], "move.start", length, angle)
    goal = _pose(table["goal"], "move.goal", length, angle)
    # A pose 1000× too large or small is the usual unit slip; the robots reach ~0.1–1 m.
    for key, pose in (("move.start", start), ("move.goal", goal)):
        if max(abs(pose[0]), abs(pose[1])) > POSE_SLIP_M:
            hint = ("these look like millimetres — set `move.units = \"mm\"`"
                    if table["units"] == "m" else "is `move.units` right?")
            raise ConfigError(
                f"`{key}` = {table[key.split('.')[1]]!r} {table['units']} is more than "
                f"{POSE_SLIP_M:g} m from the origin; {hint} (rule: a pose beyond "
                f"{POSE_SLIP_M:g} m is a unit slip; valid units: 'mm', 'm')"
            )
    _check_metres_as_mm(table, start, goal)
    if math.dist(start, goal) == 0.0:
        raise ConfigError(f"`move.goal` equals `move.start` ({table['goal']!r}): nothing to do")
    return Move(start=start, goal=goal)


def _check_metres_as_mm(table: Mapping[str, Any], start, goal) -> None:
    """Refuse a move in ``mm`` whose x and y all lie below ``METRES_AS_MM`` mm.

    The frame's origin is the base joint O_1 (docs/model.md §2): such a move keeps the platform
    centre within 1 mm of that joint, on top of the motor, with chain 1 folded back on
    itself — no usable move of the reference robot (whose workspace spans ~50–330 mm in x)
    looks like that, while metres written under ``units = "mm"`` always do.
    """
    if table["units"] != "mm":
        return
    coordinates = [abs(v) * 1e3 for pose in (start, goal) for v in pose[:2]]
    if max(coordinates) < METRES_AS_MM:
        raise ConfigError(
            f"`move.start` = {table['start']!r} and `move.goal` = {table['goal']!r} with "
            f"`move.units` = 'mm': every x and y is below {METRES_AS_MM:g} mm, i.e. the move "
            "would stay within 1 mm of the base joint O_1 at the origin; these look like "
            "metres — set `move.units = \"m\"` (rule: under 'mm' a move whose x and y are "
            f"all below {METRES_AS_MM:g} is taken for metres; valid units: 'mm', 'm')"
        )


def _parse_robot(table: Mapping[str, Any], base: Path | None) -> RobotOptions:
    checks.check_keys(table, ("parameters", "overrides", "modes", "foreshortening",
                              "singularity_bound"), "robot")
    parameters = table.get("parameters", "reference")
    if not isinstance(parameters, str):
        raise ConfigError(
            f"`robot.parameters` must be 'reference' or a TOML file path, got {parameters!r}"
        )
    if parameters != "reference":
        path = Path(parameters)
        if base is not None and not path.is_absolute():
            path = base / path
        if not path.is_file():
            raise ConfigError(
                f"`robot.parameters` = {parameters!r}: no such file (use 'reference' for the "
                f"shipped set or a path to a TOML file)"
            )
        parameters = str(path)
    overrides = table.get("overrides", {})
    if not isinstance(overrides, Mapping):
        raise ConfigError(f"`robot.overrides` must be a table, got {overrides!r}")
    pairs = tuple(
        (str(k), _override(v, f"robot.overrides.{k}")) for k, v in overrides.items()
    )
    return RobotOptions(parameters=parameters, overrides=pairs, modes=table.get("modes", 1),
                        foreshortening=table.get("foreshortening", False),
                        singularity_bound=table.get("singularity_bound"))


#: Largest magnitude of a robot override (SI): the largest real value is the modulus,
#: ~2e11 Pa; 1e300 (a gear ratio) overflowed the model (its square is inf).
OVERRIDE_MAX = 1e15


def _override(value: Any, key: str) -> float:
    number = checks.number(value, key)
    if not (number == 0.0 or 1.0 / OVERRIDE_MAX <= abs(number) <= OVERRIDE_MAX):
        raise ConfigError(f"`{key}` = {value!r} is outside the magnitudes of any robot "
                          f"({1 / OVERRIDE_MAX:g} … {OVERRIDE_MAX:g} in SI units, or 0)")
    return number


def _parse_limits(table: Mapping[str, Any]) -> tuple[tuple[str, float], ...]:
    checks.check_keys(table, tuple(LIMIT_KEYS), "limits")
    pairs = []
    for key, value in table.items():
        unit, low, high = LIMIT_KEYS[key]
        number = checks.number(value, f"limits.{key}")
        if not (low < number <= high):
            raise ConfigError(
                f"`limits.{key}` must be in ({low:g}, {high:g}] {unit}, got {value!r} "
                f"(limits are SI: {unit})"
            )
        pairs.append((key, number))
    return tuple(pairs)


def _parse_objective(table: Mapping[str, Any]) -> ObjectiveOptions:
    checks.check_keys(table, ("kind", "duration", "weights", "smoothing"), "objective")
    kind = checks.choice(table.get("kind", "minimum_time"), "objective.kind", OBJECTIVES)
    duration = table.get("duration")
    if duration is not None:
        duration = checks.in_range(duration, "objective.duration", 1e-4, 1e3, "s")
    weights = table.get("weights", {})
    if not isinstance(weights, Mapping):
        raise ConfigError(f"`objective.weights` must be a table, got {weights!r}")
    checks.check_keys(weights, WEIGHT_KEYS, "objective.weights")
    pairs = tuple((k, checks.number(v, f"objective.weights.{k}")) for k, v in weights.items())
    if pairs and kind != "weighted":
        raise ConfigError(
            f"`objective.weights` is only used with kind = 'weighted', got kind = {kind!r}"
        )
    smoothing = table.get("smoothing")
    if smoothing is not None:
        smoothing = checks.in_range(smoothing, "objective.smoothing", 0.0, 1.0, "")
    return ObjectiveOptions(kind=kind, duration=duration, weights=pairs, smoothing=smoothing)


def _parse_mesh(table: Mapping[str, Any]) -> MeshOptions:
    checks.check_keys(table, ("intervals", "degree", "tolerance", "path_tolerance", "refine",
                              "max_iterations"), "mesh")
    options = dict(table)
    if "refine" in options:
        options["refine"] = checks.boolean(options["refine"], "mesh.refine")
    for key in ("tolerance", "path_tolerance"):
        if key in options:
            options[key] = checks.number(options[key], f"mesh.{key}")
    return MeshOptions(**options)


def _parse_solver(table: Mapping[str, Any]) -> SolverOptions:
    checks.check_keys(table, ("max_iterations", "tolerance", "ipopt"), "solver")
    # untrusted: algorithmic options only, each in its range (no files, libraries, printing)
    ipopt = check_ipopt_options(table.get("ipopt", {}), "solver.ipopt")
    options = {k: v for k, v in table.items() if k != "ipopt"}
    if "tolerance" in options:
        options["tolerance"] = checks.number(options["tolerance"], "solver.tolerance")
    return SolverOptions(**options, ipopt=tuple(ipopt.items()))


def _parse_output(table: Mapping[str, Any]) -> OutputOptions:
    checks.check_keys(table, ("rate_hz", "figures", "animation", "exaggeration", "fps"), "output")
    options = dict(table)
    for key in ("figures", "animation"):
        if key in options:
            options[key] = checks.boolean(options[key], f"output.{key}")
    for key in ("rate_hz", "exaggeration"):
        if key in options:
            options[key] = checks.number(options[key], f"output.{key}")
    return OutputOptions(**options)
