"""Robust planning of the paper's move for two models, checked by independent re-simulation.

The robust plan's claim is physical: on the stiffer robot the motor-angle trajectory leaves
(almost) no residual vibration, and each model's torques are what that robot needs to follow
it. Both are checked with the ideal-servo simulator (motor angles imposed, links integrated
by LSODA), which knows nothing of the collocation.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from robust_case import nominal_paper_case

from flexmotion.errors import ConfigError
from flexmotion.planning.config import RobustOptions, parse_config
from flexmotion.planning.robust import ModelSample, RobustPlanner, model_samples
from flexmotion.sim import move_metrics, simulate, trajectory_from_plan

STIFFER = 0.15  # the second model's stiffness error
RESIDUAL_FRACTION = 0.05  # the robust residual on the stiffer robot, of the nominal plan's
TORQUE_RTOL = 0.02  # model torque vs the torque the ideal servo needs, of the peak torque


@pytest.fixture(scope="module")
def planned():
    config, planner, nominal = nominal_paper_case()
    options = RobustOptions(stiffness=(STIFFER, STIFFER), stiffness_samples=1)
    robust = RobustPlanner(planner, options).plan(config.move, nominal=nominal)
    return config, nominal, robust


def test_robust_plan_converges_and_costs_time(planned):
    _, nominal, robust = planned
    assert robust.solution.success
    assert [m.stiffness for m in robust.models] == [0.0, STIFFER]
    assert robust.t_f > nominal.t_f
    assert robust.plans[0].success  # the nominal model's slice is verified (limits, pose)
    summary = robust.summary()
    assert summary["time_ratio"] == pytest.approx(robust.t_f / nominal.t_f)
    assert len(summary["models"]) == 2


def test_stiffer_robot_is_left_at_rest_by_the_robust_command(planned):
    _, nominal, robust = planned
    stiffer = robust.plans[1].robot
    assert stiffer.params.youngs_modulus == pytest.approx(
        nominal.robot.params.youngs_modulus * (1 + STIFFER))
    residual = {}
    for name, plan in (("nominal", nominal), ("robust", robust.plan)):
        result = simulate(stiffer, trajectory_from_plan(plan), t_after=0.1, sample_rate=4000.0)
        residual[name] = float(np.max(move_metrics(stiffer, result).residual_strain))
    assert residual["robust"] < RESIDUAL_FRACTION * residual["nominal"]


def test_each_models_torques_are_what_it_needs_to_follow_the_motors(planned):
    _, _, robust = planned
    stiffer, plan = robust.plans[1].robot, robust.plans[1]
    result = simulate(stiffer, trajectory_from_plan(robust.plan), t_after=0.0,
                      sample_rate=4000.0)
    inside = result.t < robust.t_f
    planned_tau = np.asarray(plan.solution(result.t[inside]))[:3]
    error = np.max(np.abs(result.torque[:, inside] - planned_tau))
    assert error < TORQUE_RTOL * np.max(np.abs(planned_tau))


def test_model_samples_grid():
    options = RobustOptions(stiffness=(-0.2, 0.2), payload_mass=(0.0, 0.2))
    samples = model_samples(options)
    assert samples[0] == ModelSample()
    assert len(samples) == 6  # nominal, then 3 stiffness × 2 payloads minus the nominal
    assert {s.stiffness for s in samples} == {-0.2, 0.0, 0.2}
    heavy = [s for s in samples if s.payload_mass == 0.2]
    assert all(s.payload_inertia > 0 for s in heavy)
    ends = model_samples(dataclasses.replace(options, samples="diagonal",
                                             stiffness_samples=2))
    assert [(s.stiffness, s.payload_mass) for s in ends] == [(0.0, 0.0), (-0.2, 0.2),
                                                             (0.2, 0.0)]
    line = model_samples(dataclasses.replace(options, samples="diagonal",
                                             stiffness_samples=3))
    assert [(s.stiffness, s.payload_mass) for s in line] == [(0.0, 0.0), (-0.2, 0.2),
                                                             (0.0, 0.1), (0.2, 0.0)]


def test_robust_table_is_parsed_and_checked():
    base = {"move": {"units": "mm", "start": [187.5, 108.25], "goal": [217.5, 108.25]}}
    config = parse_config({**base, "robust": {"stiffness": [-0.2, 0.2],
                                              "payload_mass": [0, 0.2]}})
    assert config.robust.stiffness == (-0.2, 0.2)
    assert parse_config(base).robust is None
    with pytest.raises(ConfigError, match=r"robust\.stifness.*did you mean 'stiffness'"):
        parse_config({**base, "robust": {"stifness": [-0.2, 0.2]}})
    with pytest.raises(ConfigError, match=r"robust\.stiffness.*low ≤ high"):
        parse_config({**base, "robust": {"stiffness": [0.2, -0.2]}})
    with pytest.raises(ConfigError, match=r"robust\.method"):
        parse_config({**base, "robust": {"method": "minimax"}})
    with pytest.raises(ConfigError, match=r"robust\.payload_mass\[1\]"):
        parse_config({**base, "robust": {"payload_mass": [0, "heavy"]}})


def test_robust_outputs_extend_the_summary(planned, tmp_path):
    from flexmotion.planning import write_plan
    from flexmotion.planning.robust_outputs import MODELS_PNG, write_robust

    _, _, robust = planned
    write_plan(robust.plan, tmp_path, animation=False, figures=False)
    written = write_robust(robust, None, tmp_path)
    assert {p.name for p in written} == {"summary.json", MODELS_PNG}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["t_f_s"] == pytest.approx(robust.t_f)  # the plan written is the robust one
    block = summary["robust"]
    assert [m["stiffness_error"] for m in block["models"]] == [0.0, STIFFER]
    assert block["nominal_t_f_s"] < block["t_f_s"]


@pytest.mark.parametrize("unit, fraction", [(ModelSample(stiffness=1.0), 0.37),
                                            (ModelSample(payload_mass=1.0,
                                                         payload_inertia=8.3e-4), 0.3)])
def test_residual_is_affine_in_the_uncertain_parameters(unit, fraction):
    # The sensitivity method's ∂r/∂p is r(p + 1) − r(p): exact only if r is affine in p.
    from flexmotion.robots import Robot3RRR, reference_parameters

    params, _ = reference_parameters()
    partial = dataclasses.replace(unit, **{f: fraction * getattr(unit, f) for f in
                                           ("stiffness", "payload_mass", "payload_inertia")})
    robots = [Robot3RRR(s.parameters(params)) for s in (ModelSample(), unit, partial)]
    rng = np.random.default_rng(7)
    q = np.concatenate([[0.2, 0.11, 0.01], 0.05 * rng.standard_normal(3)])
    v, a, tau = (rng.standard_normal(n) for n in (6, 6, 3))
    r0, r1, rp = (np.asarray(r.residual(q, v, a, tau), dtype=float).ravel() for r in robots)
    np.testing.assert_allclose(rp - r0, fraction * (r1 - r0), rtol=1e-9,
                               atol=1e-12 * np.max(np.abs(r0)))
