"""The plan job: real optimal plans, warm-started from a neighbour, equal to cold plans."""

from __future__ import annotations

import numpy as np
import pytest

from flexmotion.batch.config import parse_batch_config
from flexmotion.batch.jobs import build_job
from flexmotion.batch.planjob import shifted_guess
from flexmotion.batch.results import WarmStart, execute
from flexmotion.batch.runner import run_batch
from flexmotion.batch.store import ResultStore
from flexmotion.planning.config import Move
from flexmotion.planning.guess import quintic_guess

START = (0.1875, 0.1082532, 0.0)
#: A coarse mesh without refinement keeps each solve to seconds; the optimum on it is what
#: both the warm and the cold solve must find.
PLANNER_TABLES = {"mesh": {"intervals": 4, "degree": 6, "refine": False}}
#: IPOPT tol is 1e-8 on the scaled NLP; two solves of one NLP agree far better than this.
T_F_RTOL = 1e-6


class InProcess:
    """Runs the tasks one by one here, in dispatch order (warm starts are deterministic)."""

    workers = 1

    def run(self, tasks, job):
        for task in tasks:
            yield task, execute(job, task)


def seed_trajectory(job, start, goal):
    robot, rigid, limits = job.models()
    q = quintic_guess(robot, rigid, Move(start=start, goal=goal), limits, n_t=101)
    return {"t": q.t, "tau": q.tau, "q": q.q, "qd": q.qd, "u": q.u}


@pytest.fixture(scope="module")
def config():
    return parse_batch_config({
        "moves": {"kind": "list", "units": "m", "list": [
            {"start": list(START), "goal": [0.2075, 0.1082532]},
            {"start": list(START), "goal": [0.2055, 0.1122532]},
        ]},
        "batch": {"job": "plan", "verify": False, "warm_start": "nearest",
                  "warm_start_radius": 0.01},
        **PLANNER_TABLES,
    })


def test_a_shifted_seed_starts_and_ends_at_the_new_poses_at_rest(config):
    job, _ = build_job(config)
    seed_goal = (0.2075, 0.1082532, 0.0)
    data = seed_trajectory(job, START, seed_goal)
    seed = WarmStart(key="k", start=START, goal=seed_goal, distance=0.0, trajectory=data)
    start, goal = (0.1900, 0.1100, 0.01), (0.2100, 0.1050, -0.02)
    guess = shifted_guess(seed, START, seed_goal, start, goal)
    np.testing.assert_allclose(guess.q[:3, 0], start, atol=1e-15)
    np.testing.assert_allclose(guess.q[:3, -1], goal, atol=1e-15)
    assert np.all(guess.qd[:, [0, -1]] == 0.0)
    assert guess.duration == data["t"][-1]
    # A move that is the seed translated by d gets the seed translated by d, unchanged rates.
    d = np.array([0.003, -0.002, 0.0])
    moved = shifted_guess(seed, START, seed_goal, tuple(START + d), tuple(seed_goal + d))
    np.testing.assert_allclose(moved.q[:3] - data["q"][:3], np.repeat(d[:, None], 101, 1),
                               atol=1e-15)
    np.testing.assert_allclose(moved.qd[:, 1:-1], data["qd"][:, 1:-1], atol=1e-12)


def test_warm_and_cold_batch_plans_reach_the_cold_optimum(config, tmp_path):
    job, check = build_job(config)
    run_batch(config, tmp_path, job=job, check=check, executor=InProcess(), progress=None)
    with ResultStore(tmp_path, readonly=True) as store:
        rows = store.rows()
    assert [r["status"] for r in rows] == ["solved", "solved"], [r["message"] for r in rows]
    assert rows[0]["warm_start"] is None and rows[1]["warm_start"] == rows[0]["key"]
    assert rows[1]["verification"]["warm_started"] == 1.0
    planner = _cold_planner(job)
    for row in rows:
        goal = (row["goal_x"], row["goal_y"], row["goal_phi"])
        cold = planner.plan(Move(start=START, goal=goal), verify=False)
        assert cold.nlp_success
        assert row["t_f"] == pytest.approx(cold.t_f, rel=T_F_RTOL)
        with np.load(tmp_path / row["trajectory"]) as data:
            assert data["t"][-1] == pytest.approx(row["t_f"], rel=1e-12)
            np.testing.assert_allclose(data["q"][:3, 0], START, atol=1e-9)
            np.testing.assert_allclose(data["q"][:3, -1], goal, atol=1e-9)
            assert np.abs(data["tau"]).max() <= 150.0 * (1 + 1e-6)
        assert row["active"] is not None


def _cold_planner(job):
    """The same Planner the job uses (cached per process): cold solves for the reference."""
    from flexmotion.batch.planjob import _planner

    return _planner(job)


def test_batch_plans_are_cross_checked_unless_switched_off(config, tmp_path):
    """Every solved row carries the second cold start's t_f and is not above it (the
    lower minimum is kept, as ``flexmotion plan`` does); ``cross_check = false`` skips it."""
    job, check = build_job(config)
    assert job.cross_check
    run_batch(config, tmp_path / "on", job=job, check=check, executor=InProcess(),
              progress=None)
    with ResultStore(tmp_path / "on", readonly=True) as store:
        rows = store.rows()
    for row in rows:
        figures = row["verification"]
        assert row["status"] == "solved" and "cross_check_t_f" in figures
        assert row["t_f"] <= figures["cross_check_t_f"] * (1.0 + 1e-5)
    off = parse_batch_config({
        "moves": {"kind": "list", "units": "m", "list": [
            {"start": list(START), "goal": [0.2075, 0.1082532]}]},
        "batch": {"job": "plan", "verify": False, "cross_check": False},
        **PLANNER_TABLES,
    })
    job, check = build_job(off)
    assert not job.cross_check
    run_batch(off, tmp_path / "off", job=job, check=check, executor=InProcess(),
              progress=None)
    with ResultStore(tmp_path / "off", readonly=True) as store:
        (row,) = store.rows()
    assert row["status"] == "solved" and "cross_check_t_f" not in row["verification"]


def test_the_plan_tables_singularity_bound_reaches_the_workers_planner():
    from flexmotion.batch import planjob

    moves = {"kind": "grid", "units": "mm", "start": [187.5, 108.25], "x": [150, 210],
             "y": [90, 130], "nx": 2, "ny": 2}
    job, _ = build_job(parse_batch_config({"moves": moves,
                                           "robot": {"singularity_bound": 5e-4}}))
    assert planjob._planner(job).singularity_bound == 5e-4
    from flexmotion.errors import ConfigError

    with pytest.raises(ConfigError, match=r"robot\.singularity_bound"):
        build_job(parse_batch_config({"moves": moves, "robot": {"singularity_bound": 1.0}}))
