"""Fixed-duration robust plans (minimum worst-case residual energy), checked by re-simulation.

The plan's epigraph value s claims the stiffer model's residual vibration energy after the
move. The ideal-servo simulator (motor angles imposed, links integrated by LSODA) knows
nothing of the collocation: the energy it finds after t_f must be constant (undamped links,
motors held) and equal to s·E_unit, and smaller than the energy the nominal minimum-time plan
leaves on the same robot.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from robust_case import EXAMPLE, nominal_paper_case

from flexmotion.errors import ConfigError
from flexmotion.planning import load_config
from flexmotion.planning.config import MeshOptions, RobustOptions
from flexmotion.planning.robust import ModelSample, RobustPlanner
from flexmotion.planning.robust_worst import RESIDUAL_STRAIN_UNIT, WORST_FLOOR, energy_unit
from flexmotion.planning.run import setup_from_config
from flexmotion.sim import simulate, trajectory_from_plan

STIFFER = 0.15  # the second model's stiffness error
RATIO = 1.01  # the fixed move time, × the nominal minimum time: too short to cancel fully
ENERGY_RTOL = 0.05  # NLP's residual energy against the re-simulation's (collocation 1e-6)
CONSERVATION_RTOL = 1e-5  # drift of the simulated energy after t_f (LSODA at rtol 1e-9)


@pytest.fixture(scope="module")
def planned():
    config, planner, nominal = nominal_paper_case()
    models = (ModelSample(), ModelSample(stiffness=STIFFER))
    robust_planner = RobustPlanner(planner, RobustOptions(stiffness=(STIFFER, STIFFER)),
                                   models=models)
    # one solve, no back-off: the claims checked here are the NLP's own
    robust = robust_planner.plan(config.move, nominal=nominal, duration=RATIO * nominal.t_f,
                                 backoff_rounds=0)
    return config, planner, nominal, robust


def _energy_after(robot, plan, t_f):
    result = simulate(robot, trajectory_from_plan(plan), t_after=0.03, sample_rate=4000.0)
    after = result.t > t_f + 1e-4
    return np.array([float(robot.energy(q, v)) for q, v in
                     zip(result.q[:, after].T, result.qd[:, after].T, strict=True)])


def test_fixed_duration_plan_lasts_exactly_that_long_and_ends_at_the_goal(planned):
    _, _, nominal, robust = planned
    assert robust.solution.success
    assert robust.t_f == pytest.approx(RATIO * nominal.t_f, rel=1e-12)
    # the nominal slice re-simulated: at rest at the goal
    assert robust.plans[0].verification.pose_error < 1e-6
    # this duration cannot cancel the stiffer model's mode
    assert robust.worst_residual > 10 * WORST_FLOOR
    assert robust.summary()["worst_residual"] == robust.worst_residual


def test_worst_residual_is_the_energy_the_simulated_stiffer_robot_keeps(planned):
    config, _, nominal, robust = planned
    stiffer = robust.plans[1].robot
    energy = _energy_after(stiffer, robust.plan, robust.t_f)
    assert np.ptp(energy) < CONSERVATION_RTOL * np.mean(energy)
    claimed = robust.worst_residual * energy_unit(nominal.robot, config.move.goal)
    assert np.mean(energy) == pytest.approx(claimed, rel=ENERGY_RTOL)


def test_robust_plan_leaves_less_than_the_nominal_plan(planned):
    _, _, nominal, robust = planned
    stiffer = robust.plans[1].robot
    robust_energy = np.mean(_energy_after(stiffer, robust.plan, robust.t_f))
    nominal_energy = np.mean(_energy_after(stiffer, nominal, nominal.t_f))
    assert robust_energy < 0.5 * nominal_energy


def test_energy_unit_is_a_root_strain_of_the_unit():
    planner = setup_from_config(dataclasses.replace(
        load_config(EXAMPLE), mesh=MeshOptions(intervals=2, degree=4, refine=False)))
    robot, goal = planner.robot, np.array([0.2175, 0.10825317547305482, 0.0])
    unit = energy_unit(robot, goal)
    # E = ½ k m² with m the first-mode coordinate of that strain: 4× for twice the strain
    q = np.concatenate([goal, np.zeros(robot.nq - 3)])
    q[3] = 1.0
    strain = float(np.asarray(robot.root_strain(q)).ravel()[0])
    q[3] = 2 * RESIDUAL_STRAIN_UNIT / strain
    assert float(robot.energy(q, np.zeros(robot.nq))) == pytest.approx(4 * unit, rel=1e-9)
    assert unit == pytest.approx(0.5 * robot.stiffness_matrix[3, 3] * (q[3] / 2) ** 2,
                                 rel=1e-9)


def test_fixed_duration_needs_multi_model_and_a_positive_duration(planned):
    config, planner, nominal, _ = planned
    with pytest.raises(ConfigError, match="duration"):
        RobustPlanner(planner, RobustOptions(stiffness=(0.1, 0.1)), models=(
            ModelSample(), ModelSample(stiffness=0.1))).plan(
            config.move, nominal=nominal, duration=-1.0)
    with pytest.raises(ConfigError, match="nominal ModelSample"):
        RobustPlanner(planner, RobustOptions(stiffness=(0.1, 0.1)),
                      models=(ModelSample(stiffness=0.1),))
