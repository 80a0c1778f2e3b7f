"""The plan configuration: SI conversion and a ConfigError naming key, value and what is valid."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from flexmotion.errors import ConfigError
from flexmotion.planning.config import load_config, parse_config

EXAMPLE = Path(__file__).parents[2] / "examples" / "paper_case.toml"


def paper_data() -> dict:
    return tomllib.loads(EXAMPLE.read_text())


def test_paper_case_reads_in_si():
    config = load_config(EXAMPLE)
    y = 0.1875 / math.sqrt(3)
    assert config.move.start == pytest.approx((0.1875, y, 0.0), abs=1e-15)
    assert config.move.goal == pytest.approx((0.2175, y, 0.0), abs=1e-15)
    assert config.move.distance == pytest.approx(0.030, abs=1e-15)
    assert (config.mesh.intervals, config.mesh.degree, config.mesh.tolerance) == (6, 10, 1e-6)
    assert config.objective.kind == "minimum_time" and not config.objective.fixed_time


def test_metres_and_degrees_are_converted():
    data = paper_data()
    data["move"].update(units="m", angle_units="rad", start=[0.1875, 0.1, 0.01],
                        goal=[0.2, 0.1])
    config = parse_config(data)
    assert config.move.start == (0.1875, 0.1, 0.01)
    assert config.move.goal == (0.2, 0.1, 0.0)
    data["move"].update(units="mm", angle_units="deg", start=[187.5, 100.0, 1.0])
    assert parse_config(data).move.start[2] == pytest.approx(math.radians(1.0))


@pytest.mark.parametrize(
    ("section", "key", "value", "fragments"),
    [
        ("move", "unit", "mm", ["move.unit", "did you mean 'units'"]),
        ("limits", "torque_rat_max", 1.0, ["limits.torque_rat_max", "torque_rate_max"]),
        ("mesh", "intervals", 2.5, ["mesh.intervals", "integer", "2.5"]),
        ("mesh", "degree", 100, ["mesh.degree", "[2, 40]", "100"]),
        ("move", "units", "cm", ["move.units", "'mm'", "'m'", "'cm'"]),
        ("limits", "dy_max", 0.2, ["limits.dy_max", "0.2", "m"]),
        ("limits", "torque_max", math.nan, ["limits.torque_max", "finite"]),
        ("limits", "dx_max", math.inf, ["limits.dx_max", "finite"]),
        ("limits", "stress_max", "355 MPa", ["limits.stress_max", "number", "'355 MPa'"]),
        ("objective", "kind", "min_time", ["objective.kind", "minimum_time"]),
        ("mesh", "refine", "yes", ["mesh.refine", "true or false"]),
        ("output", "rate_hz", -5.0, ["output.rate_hz", "-5.0"]),
    ],
)
def test_bad_keys_name_key_value_and_valid(section, key, value, fragments):
    data = paper_data()
    data[section][key] = value
    with pytest.raises(ConfigError) as info:
        parse_config(data)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message


def test_unknown_table_and_missing_move():
    data = paper_data()
    data["limts"] = {}
    with pytest.raises(ConfigError, match="did you mean 'limits'"):
        parse_config(data)
    with pytest.raises(ConfigError, match=r"\[move\] is required"):
        parse_config({"mesh": {}})


def test_pose_in_the_wrong_unit_is_caught():
    data = paper_data()
    data["move"]["units"] = "m"  # the numbers are mm
    with pytest.raises(ConfigError, match="move.units"):
        parse_config(data)


def test_metres_given_as_mm_are_caught_and_the_fix_is_named():
    data = paper_data()
    metres = {"start": [0.1875, 0.108, 0.0], "goal": [0.2175, 0.108, 0.0]}
    data["move"].update(units="mm", **metres)
    with pytest.raises(ConfigError, match=r"move\.units = \"m\"") as error:
        parse_config(data)
    message = str(error.value)
    assert "move.start" in message and "below 1 mm" in message and "rule:" in message
    # The fix the message names gives the paper's start (the base centroid) in SI.
    data["move"]["units"] = "m"
    assert parse_config(data).move.start == (0.1875, 0.108, 0.0)
    # One coordinate of either pose at 1 mm or more: a genuine mm move near O_1 is accepted.
    data["move"].update(units="mm", goal=[1.0, 0.1, 0.0])
    assert parse_config(data).move.goal == pytest.approx((1e-3, 1e-4, 0.0))


def test_mm_given_as_metres_name_the_fix():
    data = paper_data()
    data["move"]["units"] = "m"  # the example's numbers are mm: 187.5 "m"
    with pytest.raises(ConfigError, match=r"move\.start.*move\.units = \"mm\""):
        parse_config(data)


def test_fixed_time_objectives_need_a_duration():
    data = paper_data()
    data["objective"] = {"kind": "vibration"}
    with pytest.raises(ConfigError, match="duration"):
        parse_config(data)
    data["objective"] = {"kind": "weighted", "weights": {"time": 0.0, "energy": 1.0}}
    with pytest.raises(ConfigError, match="duration"):
        parse_config(data)
    data["objective"] = {"kind": "weighted", "weights": {"time": 1.0, "torque_rate": 0.1}}
    options = parse_config(data).objective
    assert not options.fixed_time and options.weight("torque_rate") == 0.1
    assert options.weight("energy") == 0.0


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[move\nunits = 'mm'")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def _with_bound(value) -> dict:
    return {"move": {"units": "mm", "start": [187.5, 108.25], "goal": [217.5, 108.25]},
            "robot": {"singularity_bound": value}}


@pytest.mark.parametrize("bad", [1e-3, -1e-4, "7.5e-4", True, float("nan")])
def test_a_bad_singularity_bound_is_one_line_naming_the_key(bad):

    with pytest.raises(ConfigError, match=r"robot\.singularity_bound") as error:
        parse_config(_with_bound(bad))
    assert "\n" not in str(error.value)


def test_the_singularity_bound_reaches_the_planner():
    from flexmotion.planning.problem import PATH_SINGULARITY_BOUND
    from flexmotion.planning.run import setup_from_config

    assert setup_from_config(parse_config(_with_bound(2.5e-4))).singularity_bound == 2.5e-4
    assert setup_from_config(parse_config(_with_bound(0))).singularity_bound == 0.0
    default = parse_config({"move": _with_bound(0)["move"]})
    assert setup_from_config(default).singularity_bound == PATH_SINGULARITY_BOUND
