"""The runner end to end on the quintic-estimate job: reachability, resume, executors."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from flexmotion.batch.config import parse_batch_config
from flexmotion.batch.executors import ray_unavailable_reason
from flexmotion.batch.jobs import EstimateJob, build_job
from flexmotion.batch.moves import generate_moves, move_distance
from flexmotion.batch.outputs import CSV_NAME, HEATMAP_NAME, write_outputs
from flexmotion.batch.results import MoveResult, Task
from flexmotion.batch.runner import run_batch
from flexmotion.batch.store import ResultStore

SRC = Path(__file__).resolve().parents[2] / "src"
START = [187.5, 108.2532]
UNREACHABLE = [600.0, 600.0]  # chain 1 cannot close (more than l1 + l2 from O1)
SINGULAR = [375.0, 175.0]  # singularity_measure ≈ 5e-4 < 1e-3


def grid(nx=3, ny=3, **batch):
    return parse_batch_config({
        "moves": {"kind": "grid", "units": "mm", "start": START, "x": [150, 230],
                  "y": [80, 140], "nx": nx, "ny": ny},
        "batch": {"job": "estimate", "workers": 2, **batch},
    })


def direct_estimates(config):
    """t_f of every reachable move by calling the job in this process (the second path)."""
    job, check = build_job(config)
    estimates = {}
    for move in generate_moves(config.moves):
        try:
            check(move.start), check(move.goal)
        except ValueError:  # WorkspaceError, SingularityError
            continue
        estimates[move.key] = job(Task(move=move, time_limit=60, hard_timeout=60)).t_f
    return estimates


class FailOn(EstimateJob):
    """The estimate, except that one move raises (as a solver bug would)."""

    def __call__(self, task):
        if task.move.index == 1:
            raise RuntimeError("solver exploded")
        return super().__call__(task)


class Recording:
    """Runs in-process for the test of warm starts: remembers the tasks it was given."""

    name = "recording"

    def __init__(self):
        self.tasks = []

    def __call__(self, task):
        self.tasks.append(task)
        return MoveResult("solved", t_f=1.0 + task.move.index,
                          trajectory={"t": np.array([0.0, 1.0]), "index": np.array(
                              [task.move.index])})


class InProcess:
    """An executor that runs tasks one by one in this process (order = dispatch order)."""

    workers = 1

    def run(self, tasks, job):
        from flexmotion.batch.results import execute

        for task in tasks:
            yield task, execute(job, task)


def test_unreachable_singular_and_failing_moves_are_recorded_while_the_rest_solve(tmp_path):
    config = parse_batch_config({
        "moves": {"kind": "list", "units": "mm", "list": [
            {"start": START, "goal": [200.0, 120.0]},
            {"start": START, "goal": [160.0, 90.0]},  # the job raises on this one
            {"start": START, "goal": UNREACHABLE},
            {"start": SINGULAR, "goal": START},
            {"start": START, "goal": [210.0, 80.0]},
        ]},
        "batch": {"job": "estimate", "workers": 1},
    })
    job, check = build_job(config)
    summary = run_batch(config, tmp_path, job=FailOn(job.plan), check=check, progress=None)
    with ResultStore(tmp_path, readonly=True) as store:
        rows = store.rows()
    status = [r["status"] for r in rows]
    assert status == ["solved", "failed", "unreachable", "singular", "solved"]
    assert "solver exploded" in rows[1]["message"]
    assert "goal pose" in rows[2]["message"] and "cannot close" in rows[2]["message"]
    assert "start pose" in rows[3]["message"] and "singular" in rows[3]["message"]
    assert rows[2]["attempts"] == rows[3]["attempts"] == 1 and rows[2]["worker"] == ""
    assert (summary.ran, summary.prechecked) == (3, 2)
    expected = direct_estimates(config)
    for row in rows:
        if row["status"] == "solved":
            assert row["t_f"] == pytest.approx(expected[row["key"]], rel=1e-12)
            # The active limit is met exactly at t_f; the sampled trajectory confirms it.
            assert row["verification"][f"ratio_{row['active']}"] == pytest.approx(1.0, abs=2e-3)
            with np.load(tmp_path / row["trajectory"]) as data:
                assert data["t"][-1] == pytest.approx(row["t_f"])
    # Outputs: the CSV holds every move; the heat map is drawn.
    written = write_outputs(tmp_path)
    assert {p.name for p in written} == {CSV_NAME, HEATMAP_NAME}
    lines = (tmp_path / CSV_NAME).read_text().splitlines()
    assert len(lines) == 1 + 5 and lines[0].startswith("key,index,start_x_m")
    # A rerun only retries the failed move when asked, and keeps the others.
    again = run_batch(config, tmp_path, job=FailOn(job.plan), check=check, progress=None)
    assert (again.ran, again.skipped) == (0, 5)


class Costed(Recording):
    """A recording job with a cost: the move's goal x (m), larger first under LPT."""

    def cost(self, move):
        return move.goal[0]


@pytest.mark.parametrize("workers, warm, longest_first", [
    (2, "none", True), (1, "none", False), (2, "nearest", False)])
def test_several_workers_take_the_costliest_moves_first(workers, warm, longest_first, tmp_path):
    # With more than one worker and no warm starts the moves go out longest first (LPT), so
    # the batch does not end on one long move; else in the order they were generated.
    config = grid(3, 2, workers=workers, warm_start=warm, warm_start_radius=0.05)
    job = Costed()
    run_batch(config, tmp_path, job=job, executor=InProcess(), progress=None)
    sent = [t.move for t in job.tasks]
    generated = generate_moves(config.moves)
    assert sorted(m.key for m in sent) == sorted(m.key for m in generated)  # every move once
    if longest_first:
        costs = [job.cost(m) for m in sent]
        assert costs == sorted(costs, reverse=True) and costs[0] > costs[-1]
        ties = [m.index for m in sent if m.goal[0] == sent[0].goal[0]]
        assert ties == sorted(ties)  # equal costs keep their order
    else:
        assert [m.index for m in sent] == sorted(m.index for m in sent)


def test_a_plan_jobs_cost_is_the_quintic_estimate_of_the_move():
    # The cost the plan job orders by is the estimate job's t_f (the same quintic duration
    # reached through quintic_guess), and it ranks the benchmark grid's cheap horizontal moves
    # below its diagonal ones.
    config = parse_batch_config({
        "moves": {"kind": "grid", "units": "mm", "start": START,
                  "x": [START[0] - 30, START[0] + 30], "y": [START[1] - 30, START[1] + 30],
                  "nx": 3, "ny": 3},
        "batch": {"job": "plan", "workers": 2},
        "mesh": {"intervals": 6, "degree": 10, "refine": False},
    })
    plan_job, _ = build_job(config)
    estimate = EstimateJob(plan_job.plan)
    moves = [m for m in generate_moves(config.moves) if m.goal != m.start]
    costs = {m.key: plan_job.cost(m) for m in moves}
    for m in moves:
        t_f = estimate(Task(move=m, time_limit=60, hard_timeout=60)).t_f
        assert costs[m.key] == pytest.approx(t_f, rel=1e-12)
    horizontal = [costs[m.key] for m in moves if abs(m.goal[1] - m.start[1]) < 1e-9]
    diagonal = [costs[m.key] for m in moves if abs(m.goal[0] - m.start[0]) > 1e-3
                and abs(m.goal[1] - m.start[1]) > 1e-3]
    assert len(horizontal) == 2 and len(diagonal) == 4 and max(horizontal) < min(diagonal)


def test_warm_starts_come_from_the_nearest_solved_move(tmp_path):
    config = grid(4, 3, warm_start="nearest", warm_start_radius=0.05)
    job = Recording()
    run_batch(config, tmp_path, job=job, executor=InProcess(), progress=None)
    moves = generate_moves(config.moves)
    by_key = {m.key: m for m in moves}
    assert job.tasks[0].warm_start is None  # nothing solved yet
    for i, task in enumerate(job.tasks[1:], start=1):
        solved_before = [t.move for t in job.tasks[:i]]
        nearest = min(solved_before, key=lambda m: move_distance(m, task.move))
        distance = move_distance(nearest, task.move)
        if distance <= 0.05:
            assert task.warm_start.key == nearest.key
            assert task.warm_start.distance == pytest.approx(distance)
            assert int(task.warm_start.trajectory["index"][0]) == by_key[nearest.key].index
        else:
            assert task.warm_start is None
    with ResultStore(tmp_path, readonly=True) as store:
        seeds = {r["key"]: r["warm_start"] for r in store.rows()}
    assert seeds == {t.move.key: t.warm_start.key if t.warm_start else None for t in job.tasks}


DRIVER = textwrap.dedent("""
    import os, sys, time
    from flexmotion.batch.config import load_batch_config
    from flexmotion.batch.jobs import EstimateJob, build_job
    from flexmotion.batch.runner import run_batch

    class SlowEstimate(EstimateJob):
        # The estimate, slowed down so that the parent can be killed in the middle of a
        # batch; logs every move it starts.
        def __call__(self, task):
            with open(os.environ["BATCH_LOG"], "a") as log:
                log.write(task.move.key + "\\n")
            time.sleep(0.25)
            return super().__call__(task)

    if __name__ == "__main__":
        config = load_batch_config(sys.argv[1])
        job, check = build_job(config)
        run_batch(config, sys.argv[2], job=SlowEstimate(job.plan), check=check, progress=None)
""")


def test_a_killed_run_resumes_and_every_move_is_done_exactly_once(tmp_path):
    (tmp_path / "driver.py").write_text(DRIVER)
    (tmp_path / "batch.toml").write_text(textwrap.dedent(f"""
        [moves]
        kind = "grid"
        units = "mm"
        start = {START}
        x = [150, 230]
        y = [80, 140]
        nx = 4
        ny = 3
        [batch]
        job = "estimate"
        workers = 2
    """))
    out = tmp_path / "out"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(SRC))
    command = [sys.executable, str(tmp_path / "driver.py"), str(tmp_path / "batch.toml"),
               str(out)]
    first = subprocess.Popen(command, env={**env, "BATCH_LOG": str(tmp_path / "log1")},
                             start_new_session=True)
    try:
        done_at_kill = _wait_for_solved(out, 5, first)
        first.send_signal(signal.SIGKILL)  # the parent dies; its workers find the pipe closed
        first.wait(10)
        with ResultStore(out, readonly=True) as store:
            done_at_kill = {r["key"] for r in store.rows(status="solved")}
        assert 5 <= len(done_at_kill) < 11  # killed midway
        rerun = subprocess.run(command, env={**env, "BATCH_LOG": str(tmp_path / "log2")},
                               timeout=120)
        assert rerun.returncode == 0
    finally:
        _kill_group(first)
    config = grid(4, 3)
    expected = direct_estimates(config)
    with ResultStore(out, readonly=True) as store:
        rows = store.rows()
    assert sorted(r["key"] for r in rows) == sorted(expected)  # every move, once
    assert all(r["status"] == "solved" and r["attempts"] == 1 for r in rows
               if r["key"] in done_at_kill)
    for row in rows:
        assert row["status"] == "solved"
        assert row["t_f"] == pytest.approx(expected[row["key"]], rel=1e-12)
        assert (out / row["trajectory"]).is_file()
    rerun_started = set((tmp_path / "log2").read_text().split())
    assert rerun_started.isdisjoint(done_at_kill)  # finished results were not redone
    assert rerun_started == set(expected) - done_at_kill


def _wait_for_solved(out: Path, count: int, process, timeout: float = 60.0) -> set:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise AssertionError(f"the batch ended before it was killed ({process.returncode})")
        if (out / "results.sqlite").is_file():
            try:
                with ResultStore(out, readonly=True) as store:
                    solved = {r["key"] for r in store.rows(status="solved")}
            except Exception:  # noqa: BLE001 - the schema may not exist yet
                solved = set()
            if len(solved) >= count:
                return solved
        time.sleep(0.02)
    raise AssertionError("the batch did not record results in time")


def _kill_group(process) -> None:
    """End what is left of the session the test started (orphaned workers, if any)."""
    try:
        os.killpg(process.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


RAY_REASON = ray_unavailable_reason()


class CrashOn(EstimateJob):
    """The estimate, except that the worker process dies on one move."""

    def __call__(self, task):
        if task.move.index == 2:
            os.kill(os.getpid(), signal.SIGKILL)
        return super().__call__(task)


class HangOn(EstimateJob):
    """The estimate, except that one move ignores the worker's alarm and hangs."""

    def __call__(self, task):
        if task.move.index == 1:
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
            time.sleep(60)
        return super().__call__(task)


@pytest.fixture
def local_ray():
    """A local Ray instance for the test (RayExecutor leaves an initialised Ray running)."""
    import ray
    from ray import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        yield ray
    finally:
        ray.shutdown()
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


@pytest.mark.skipif(RAY_REASON is not None, reason=str(RAY_REASON))
def test_ray_in_local_mode_gives_the_process_pool_results(tmp_path, local_ray):
    pool = run_batch(grid(2, 2, warm_start="none", workers=1), tmp_path / "pool",
                     progress=None)
    ray = run_batch(grid(2, 2, warm_start="none", executor="ray", workers=2), tmp_path / "ray",
                    progress=None)
    assert local_ray.is_initialized()
    assert pool.ran == ray.ran == 4
    with ResultStore(tmp_path / "pool", readonly=True) as a, \
            ResultStore(tmp_path / "ray", readonly=True) as b:
        rows_pool, rows_ray = a.rows(), b.rows()
    assert [r["key"] for r in rows_pool] == [r["key"] for r in rows_ray]
    for p, r in zip(rows_pool, rows_ray, strict=True):
        assert (p["status"], p["active"]) == (r["status"], r["active"]) == ("solved", p["active"])
        assert p["t_f"] == r["t_f"]  # the same computation, bit for bit
        assert p["verification"] == r["verification"]
        with np.load(tmp_path / "pool" / p["trajectory"]) as x, \
                np.load(tmp_path / "ray" / r["trajectory"]) as y:
            np.testing.assert_array_equal(x["tau"], y["tau"])
    assert {r["worker"] for r in rows_ray}.isdisjoint({p["worker"] for p in rows_pool})
    assert math.isfinite(sum(r["t_f"] for r in rows_ray))
    # A Ray worker that dies costs only its move.
    config = grid(2, 2, executor="ray", workers=2)
    job, check = build_job(config)
    run_batch(config, tmp_path / "crash", job=CrashOn(job.plan), check=check, progress=None)
    with ResultStore(tmp_path / "crash", readonly=True) as store:
        status = {r["idx"]: (r["status"], r["message"]) for r in store.rows()}
    assert status[2][0] == "crashed" and "Ray task failed" in status[2][1]
    assert all(status[i][0] == "solved" for i in (0, 1, 3))
    # A Ray task that hangs past the hard timeout is cancelled; the others finish.
    config = grid(2, 2, executor="ray", workers=2, time_limit=3.0, kill_after=3.0)
    start = time.monotonic()
    run_batch(config, tmp_path / "hang", job=HangOn(job.plan), check=check, progress=None)
    assert time.monotonic() - start < 40  # far below the 60 s the task would sleep
    with ResultStore(tmp_path / "hang", readonly=True) as store:
        status = {r["idx"]: (r["status"], r["message"]) for r in store.rows()}
    assert status[1][0] == "timeout" and "cancelled by the parent" in status[1][1]
    assert all(status[i][0] == "solved" for i in (0, 2, 3))
