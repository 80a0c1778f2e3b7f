"""Property-based hardening tests: malformed input gets a flexmotion error.

Random mutations of valid configurations — values replaced by values of any TOML type
(including NaN, ±inf, huge and negative numbers, empty and nested tables), keys deleted,
unknown and misspelt keys added — and random TOML text are fed to the plan-config loader,
the batch-config loader, the robot-parameter loader and the ``flexmotion check`` command in
process. The property: each input either is accepted or raises a
:class:`~flexmotion.errors.FlexmotionError` (the CLI: exit code 2 and one line on stderr),
never another exception, and never takes longer than the deadline.
"""

from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from flexmotion.batch.config import load_batch_config, parse_batch_config
from flexmotion.cli import EXIT_INPUT, EXIT_OK, main
from flexmotion.errors import FlexmotionError
from flexmotion.planning import load_config, parse_config
from flexmotion.robots.parameters import load_parameters, parameters_from_dict

ROOT = Path(__file__).resolve().parents[1]
PLAN = tomllib.loads((ROOT / "examples" / "paper_case.toml").read_text())
BATCH = tomllib.loads((ROOT / "examples" / "batch_grid.toml").read_text())
ROBOT = tomllib.loads(
    (ROOT / "src" / "flexmotion" / "robots" / "data" / "reference.toml").read_text())

# Budgets (the whole file must run in well under a minute on the shared machine).
PARSE_EXAMPLES = 500
CLI_EXAMPLES = 60
POSE_EXAMPLES = 100
PARSE_DEADLINE_MS = 2000
CLI_DEADLINE_MS = 20000  # a mutated config may ask for a new robot model (modes up to 6)

scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-10**12, max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, math.nan, math.inf, -math.inf, "", "mm", "m",
                     "deg", "rad", "reference", "energy", "grid", "plan", "nope"]),
    st.text(max_size=8),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4),
                            st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=6,
)


def _paths(data, prefix=()):
    """Every key path in nested tables."""
    for key, value in data.items():
        yield (*prefix, key)
        if isinstance(value, dict):
            yield from _paths(value, (*prefix, key))


def _near_miss(key: str, draw) -> str:
    """A misspelling of ``key`` (one character dropped, swapped or doubled)."""
    if len(key) < 2:
        return key + "x"
    i = draw(st.integers(0, len(key) - 2))
    kind = draw(st.sampled_from(["drop", "swap", "double"]))
    if kind == "drop":
        return key[:i] + key[i + 1:]
    if kind == "swap":
        return key[:i] + key[i + 1] + key[i] + key[i + 2:]
    return key[:i] + key[i] + key[i:]


@st.composite
def mutated(draw, base):
    """``base`` with 1–3 random mutations."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(data))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        *parents, key = path
        table = data
        for p in parents:
            table = table[p]
        action = draw(st.sampled_from(["replace", "replace", "delete", "unknown", "misspell"]))
        if action == "replace":
            table[key] = draw(values)
        elif action == "delete":
            del table[key]
        elif action == "unknown":
            table[draw(st.text(min_size=1, max_size=8))] = draw(values)
        elif key in table:
            table[_near_miss(key, draw)] = table.pop(key)
    return data


def _outcome(function, *args, **kwargs):
    """What ``function`` gives for an untrusted input: its value, or the FlexmotionError it
    raised; any other exception propagates and fails the test."""
    try:
        result = function(*args, **kwargs)
    except FlexmotionError as exc:
        event(f"rejected: {type(exc).__name__}")
        return exc
    event("accepted")
    return result


def _refused_in_words(outcome) -> bool:
    """A rejection as the contract has it: a FlexmotionError with a message."""
    return isinstance(outcome, FlexmotionError) and bool(str(outcome).strip())


def _kind(outcome):
    """The type name of an accepted value, or of each part of a tuple of them."""
    if isinstance(outcome, tuple):
        return tuple(type(part).__name__ for part in outcome)
    return type(outcome).__name__


#: What the robot-parameter loaders return when they accept their input.
PARAMETERS = ("RobotParameters", "Limits")


FAST = settings(max_examples=PARSE_EXAMPLES, deadline=PARSE_DEADLINE_MS,
                suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(mutated(PLAN))
def test_plan_config_mutations(data):
    outcome = _outcome(parse_config, data, base=ROOT / "examples")
    assert _refused_in_words(outcome) or _kind(outcome) == "PlanConfig", outcome


@FAST
@given(mutated(BATCH))
def test_batch_config_mutations(data):
    outcome = _outcome(parse_batch_config, data, base=ROOT / "examples")
    assert _refused_in_words(outcome) or _kind(outcome) == "BatchConfig", outcome


# A mutated value in other units is accepted from Python with a unit-slip warning (the CLI
# refuses it): expected here, not a test's stray warning.
@pytest.mark.filterwarnings(r"ignore:(Limits|RobotParameters)\.:UserWarning")
@FAST
@given(mutated(ROBOT))
def test_robot_parameter_mutations(data):
    outcome = _outcome(parameters_from_dict, data, source="fuzz")
    assert _refused_in_words(outcome) or _kind(outcome) == PARAMETERS, outcome


@FAST
@given(st.one_of(st.text(max_size=200),
                 st.binary(max_size=100).map(lambda b: b.decode("latin-1"))))
def test_random_text_files(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("fuzz") / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogateescape")
    for loader, returns in ((load_config, "PlanConfig"), (load_batch_config, "BatchConfig"),
                            (load_parameters, PARAMETERS)):
        outcome = _outcome(loader, path)
        assert _refused_in_words(outcome) or _kind(outcome) == returns, (loader, outcome)


@pytest.mark.filterwarnings("ignore")
@settings(max_examples=CLI_EXAMPLES, deadline=CLI_DEADLINE_MS,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
          )
@given(mutated(PLAN))
def test_cli_check_on_mutated_configs(tmp_path_factory, capsys, data):
    path = tmp_path_factory.mktemp("cli") / "case.toml"
    try:
        path.write_text(tomli_w.dumps(data))
    except (TypeError, ValueError):  # not representable in TOML (e.g. a mixed array)
        event("not TOML")
        return
    capsys.readouterr()
    code = main(["check", str(path)])
    err = capsys.readouterr().err
    assert code in (EXIT_OK, EXIT_INPUT), err
    event(f"exit {code}")
    if code == EXIT_INPUT:
        assert err.startswith("error: ") and err.count("\n") == 1, err
        assert "Traceback" not in err
    else:
        assert err == ""


def test_mutations_do_reach_the_validation():
    """The fuzzing is not vacuous: the unmodified configurations pass, and known bad values
    get a message naming their key."""
    parse_config(PLAN, base=ROOT / "examples")
    parse_batch_config(BATCH, base=ROOT / "examples")
    parameters_from_dict(ROBOT, source="reference")
    for table, key, value in (("limits", "dy_max", math.nan), ("mesh", "degree", 0),
                              ("move", "units", "inch")):
        data = copy.deepcopy(PLAN)
        data[table][key] = value
        with pytest.raises(FlexmotionError, match=key):
            parse_config(data)
    data = copy.deepcopy(PLAN)
    data["limits"]["dymax"] = data["limits"].pop("dy_max")
    with pytest.raises(FlexmotionError, match="did you mean 'dy_max'"):
        parse_config(data)
    # Sizes that would never finish: a 10⁴ × 10⁴ batch grid.
    data = copy.deepcopy(BATCH)
    data["moves"].update(nx=10_000, ny=10_000)
    with pytest.raises(FlexmotionError, match="at most 1000000 per batch"):
        parse_batch_config(data)


# mm (and degrees): a box around the reference workspace (centre (187.5, 108.3) mm).
poses = st.lists(st.floats(min_value=-100.0, max_value=500.0), min_size=2, max_size=3)


@pytest.mark.filterwarnings("ignore")
@settings(max_examples=POSE_EXAMPLES, deadline=CLI_DEADLINE_MS,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(poses, poses)
def test_cli_check_on_random_poses(tmp_path_factory, capsys, start, goal):
    """Any pose in a box around the workspace: reachable (exit 0) or a one-line reason
    (exit 2) naming the chain that cannot close, the singularity or the unit slip (every
    coordinate below 1 under "mm") — never a crash."""
    data = copy.deepcopy(PLAN)
    data["move"].update(start=start, goal=goal)
    path = tmp_path_factory.mktemp("pose") / "case.toml"
    path.write_text(tomli_w.dumps(data))
    capsys.readouterr()
    code = main(["check", str(path)])
    err = capsys.readouterr().err
    event(f"exit {code}")
    assert code in (EXIT_OK, EXIT_INPUT), err
    if code == EXIT_INPUT:
        assert err.startswith("error: ") and err.count("\n") == 1, err
        reasons = ("chain", "singular", "workspace", "equals", "move.units")
        assert any(word in err for word in reasons), err


def _api_constructors():
    """Public constructors a script calls with user data, keyed by the argument fuzzed."""
    from flexmotion import ocp
    from flexmotion.planning import (
        MeshOptions,
        Move,
        ObjectiveOptions,
        OutputOptions,
        SolverOptions,
    )
    from flexmotion.robots import Limits

    return {
        "Move.start": lambda v: Move(v, (0.2175, 0.108, 0.0)),
        "Move.goal": lambda v: Move((0.1875, 0.108, 0.0), (v, 0.108, 0.0)),
        "ObjectiveOptions.duration": lambda v: ObjectiveOptions(kind="energy", duration=v),
        "ObjectiveOptions.weights": lambda v: ObjectiveOptions(kind="weighted",
                                                               weights=(("time", v),)),
        "MeshOptions.intervals": lambda v: MeshOptions(intervals=v),
        "MeshOptions.tolerance": lambda v: MeshOptions(tolerance=v),
        "SolverOptions.max_iterations": lambda v: SolverOptions(max_iterations=v),
        "OutputOptions.rate_hz": lambda v: OutputOptions(rate_hz=v),
        "Limits.dy_max": lambda v: Limits(dy_max=v),
        "Variable.scale": lambda v: ocp.Variable("x", scale=v),
        "Variable.guess": lambda v: ocp.Variable("x", -1.0, 1.0, guess=v),
        "Variable.lower": lambda v: ocp.Variable("x", lower=v, upper=1.0),
        "Mesh.uniform": lambda v: ocp.Mesh.uniform(v, 4),
    }


API = _api_constructors()


@pytest.mark.filterwarnings("ignore")
@settings(max_examples=PARSE_EXAMPLES, deadline=PARSE_DEADLINE_MS)
@given(st.sampled_from(sorted(API)), st.one_of(values, st.none(), st.tuples(scalars, scalars)))
def test_python_api_constructors(name, value):
    outcome = _outcome(API[name], value)
    assert _refused_in_words(outcome) or _kind(outcome) == name.split(".")[0], outcome


range_parts = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                        st.integers(-10**12, 10**12).map(str), st.text(max_size=5))


@settings(max_examples=PARSE_EXAMPLES, deadline=PARSE_DEADLINE_MS)
@given(st.one_of(st.lists(range_parts, min_size=1, max_size=4).map(":".join),
                 st.text(max_size=20)))
def test_sweep_range_argument(text):
    """``--torque-rate A:B:N``: a usable sweep (finite, ordered, a bounded number of plans)
    or a ConfigError."""
    from flexmotion.cli import SWEEP_MAX_POINTS, parse_range

    try:
        low, high, count = parse_range(text)
    except FlexmotionError:
        event("rejected")
        return
    event("accepted")
    assert 0 < low <= high < math.inf and 1 <= count <= SWEEP_MAX_POINTS
