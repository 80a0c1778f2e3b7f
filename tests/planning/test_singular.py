"""Singular and unreachable goals get a diagnosis, not a solve (Planner.plan and the CLI).

The references are geometric and independent of the robot's singularity measure (1/cond of
the closure Jacobian): a chain is stretched when |B_i − O_i| = l1 + l2 (a serial
singularity) and cannot close beyond it; the platform gains a freedom (a parallel
singularity) where the three passive rods' lines meet in one point, found here as the root
of the 3 × 3 determinant of the lines' homogeneous coordinates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from flexmotion.cli import EXIT_INPUT, main
from flexmotion.errors import SingularityError, WorkspaceError
from flexmotion.planning import MeshOptions, Move, SolverOptions, planner_for
from flexmotion.robots import reference_parameters

# The errors come before any solve; a small mesh keeps the Planner cheap to build.
MESH = MeshOptions(intervals=3, degree=4, refine=False)
SOLVER = SolverOptions(max_iterations=50)
#: Direction (from the base centroid) along which chain 1 is stretched: away from O_1.
STRETCH_DIRECTION = math.radians(30.0)


@pytest.fixture(scope="module")
def planner():
    params, limits = reference_parameters()
    return planner_for(params, limits, mesh=MESH, solver=SOLVER)


@pytest.fixture(scope="module")
def home(planner):
    return tuple(planner.robot.geometry.home_pose)


def chain1_at(planner, reach: float) -> tuple[float, float, float]:
    """The pose at φ = 0 on the ray from the centroid where |B_1 − O_1| = ``reach``."""
    geo = planner.robot.geometry
    centre = geo.home_pose[:2]
    u = np.array([math.cos(STRETCH_DIRECTION), math.sin(STRETCH_DIRECTION)])
    c = centre + geo.offsets[0] - geo.base[0]  # B_1 − O_1 at the centroid
    b = c @ u
    s = -b + math.sqrt(b * b - (c @ c - reach**2))  # |c + s·u| = reach
    return (*(centre + s * u), 0.0)


def rods_concurrency(planner, phi: float) -> float:
    """det of the three passive rods' lines (a, b, c) at the centroid and orientation φ."""
    robot, geo = planner.robot, planner.robot.geometry
    eta = np.array([*geo.home_pose[:2], phi])
    theta = robot.inverse_kinematics(eta)
    rotation = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    lines = []
    for i in range(3):
        elbow = geo.base[i] + geo.l1 * np.array([math.cos(theta[i]), math.sin(theta[i])])
        vertex = eta[:2] + rotation @ geo.offsets[i]
        d = (vertex - elbow) / np.linalg.norm(vertex - elbow)
        normal = np.array([-d[1], d[0]])
        lines.append([normal[0], normal[1], -normal @ vertex])
    return float(np.linalg.det(lines))


def write_config(tmp_path, goal_m) -> str:
    path = tmp_path / "move.toml"
    path.write_text(
        '[move]\nunits = "m"\nangle_units = "rad"\n'
        "start = [0.1875, 0.10825317547305482, 0.0]\n"
        f"goal = [{float(goal_m[0])!r}, {float(goal_m[1])!r}, {float(goal_m[2])!r}]\n"
        "[mesh]\nintervals = 3\ndegree = 4\nrefine = false\n"
    )
    return str(path)


def plan_cli(tmp_path, capsys, goal) -> str:
    """Run ``flexmotion plan``: exit code 2, one line on stderr, nothing written."""
    out = tmp_path / "out"
    code = main(["plan", write_config(tmp_path, goal), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == EXIT_INPUT
    assert "\n" not in err and "Traceback" not in err and err.startswith("error:")
    assert not out.exists() or not any(out.iterdir())
    return err


def test_a_stretched_chain_is_singular_and_just_inside_it_is_usable(planner, home):
    geo = planner.robot.geometry
    reach = geo.l1 + geo.l2
    stretched = chain1_at(planner, reach - 1e-9)
    vertex = np.array(stretched[:2]) + geo.offsets[0]
    assert np.linalg.norm(vertex - geo.base[0]) == pytest.approx(reach - 1e-9, abs=1e-12)
    with pytest.raises(SingularityError, match=r"move goal .*singularity_measure"):
        planner.plan(Move(home, stretched))
    # 5 mm short of the stretch the same ray is usable: the error is the stretch, not the ray.
    planner.check_move(Move(home, chain1_at(planner, reach - 5e-3)))


def test_an_unreachable_goal_names_the_chain_that_cannot_close(planner, home):
    geo = planner.robot.geometry
    beyond = chain1_at(planner, geo.l1 + geo.l2 + 1e-3)
    with pytest.raises(WorkspaceError, match=r"move goal .*chain 1 cannot close") as error:
        planner.plan(Move(home, beyond))
    # It reports the distance that is too long: l1 + l2 + 1 mm, against [0, l1 + l2].
    assert f"{geo.l1 + geo.l2 + 1e-3:.6g} m must lie in" in str(error.value)


def test_the_rods_meeting_in_one_point_is_a_singular_goal(planner, home):
    # The lines' determinant changes sign between −0.9 and −0.8 rad at the centroid.
    phi = brentq(lambda p: rods_concurrency(planner, p), -0.9, -0.8, xtol=1e-12)
    singular = (home[0], home[1], phi)
    with pytest.raises(SingularityError, match=r"move goal .*singularity_measure"):
        planner.plan(Move(home, singular))
    # A turn past it (each end usable) is refused because its straight line crosses it.
    past = (home[0], home[1], phi - 0.3)
    planner.check_move(Move(past, past))
    with pytest.raises(SingularityError, match="straight line .* crosses a parallel singularity"):
        planner.plan(Move(home, past))


def test_cli_plan_diagnoses_singular_and_unreachable_goals(planner, tmp_path, capsys):
    geo = planner.robot.geometry
    line = plan_cli(tmp_path, capsys, chain1_at(planner, geo.l1 + geo.l2 - 1e-9))
    assert "move goal" in line and "singularity" in line
    line = plan_cli(tmp_path, capsys, chain1_at(planner, geo.l1 + geo.l2 + 1e-3))
    assert "move goal" in line and "chain 1 cannot close" in line
