"""Run a batch: decide what to run, hand it to an executor, record every result.

One code path for every executor: :func:`run_batch` generates the moves, skips those the
store already holds, records unreachable and singular moves without solving them, picks a
warm start for each remaining move when it is dispatched (the nearest solved move within
``batch.warm_start_radius``), and writes each result (trajectory file first, then its row) as
it arrives. Progress goes to stderr; the return value summarises the run.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from flexmotion.batch.config import BatchConfig, Pose
from flexmotion.batch.executors import Executor, make_executor
from flexmotion.batch.moves import BatchMove, generate_moves
from flexmotion.batch.results import HAS_TRAJECTORY, Job, MoveResult, Task, WarmStart
from flexmotion.batch.store import TRAJECTORY_DIR, ResultStore, write_trajectory
from flexmotion.errors import SingularityError, WorkspaceError
from flexmotion.outdir import DirectoryLock

__all__ = ["BatchSummary", "Progress", "run_batch"]

#: Seconds between progress lines when stderr is not a terminal (a log file).
LOG_INTERVAL_S = 10.0
BAR_WIDTH = 24


@dataclass(frozen=True)
class BatchSummary:
    """What a run did.

    Attributes
    ----------
    total : int
        Moves in the batch.
    skipped : int
        Moves already in the store from an earlier run (not run again).
    ran : int
        Moves run by the executor in this run.
    prechecked : int
        Moves recorded unreachable or singular without solving.
    counts : dict of str to int
        Moves of the whole store in each status, after the run.
    wall_time : float
        Seconds the run took.
    warm_started : int
        Moves of this run that started from another move's solution.
    interrupted : bool
        True when the run was stopped (Ctrl-C) before every move ran.
    """

    total: int
    skipped: int
    ran: int
    prechecked: int
    counts: dict[str, int] = field(default_factory=dict)
    wall_time: float = 0.0
    warm_started: int = 0
    interrupted: bool = False

    @property
    def throughput(self) -> float:
        """Moves run per minute of wall time in this run."""
        return 60.0 * self.ran / self.wall_time if self.wall_time > 0 else 0.0

    def format(self) -> str:
        """A few lines for the terminal."""
        counts = ", ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))
        head = "interrupted" if self.interrupted else "done"
        return (
            f"batch {head}: {self.total} moves ({counts}); this run: {self.ran} run, "
            f"{self.prechecked} unreachable/singular, {self.skipped} already done; "
            f"{self.warm_started} warm-started; {self.wall_time:.1f} s, "
            f"{self.throughput:.1f} moves/min"
            + ("\nrerun the same command to resume" if self.interrupted else "")
        )


class Progress:
    """A progress bar with throughput and ETA on a text stream (plain stderr).

    On a terminal the bar redraws in place; otherwise a line is written at most every
    ``LOG_INTERVAL_S`` seconds, and at the end.
    """

    def __init__(self, total: int, *, stream: TextIO | None = sys.stderr) -> None:
        self.total = total
        self.stream = stream
        self.done = 0
        self.counts: dict[str, int] = {}
        self.start = time.monotonic()
        self._last = -math.inf
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def update(self, status: str) -> None:
        """Count one finished move."""
        self.done += 1
        self.counts[status] = self.counts.get(status, 0) + 1
        now = time.monotonic()
        if self.stream is None:
            return
        if self._tty or now - self._last >= LOG_INTERVAL_S or self.done == self.total:
            self._last = now
            end = "" if self._tty and self.done < self.total else "\n"
            self.stream.write(("\r" if self._tty else "") + self.line(now) + end)
            self.stream.flush()

    def line(self, now: float | None = None) -> str:
        """The current progress line."""
        elapsed = (time.monotonic() if now is None else now) - self.start
        fraction = self.done / self.total if self.total else 1.0
        filled = int(round(BAR_WIDTH * fraction))
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        counts = " ".join(f"{k} {v}" for k, v in sorted(self.counts.items()))
        return (
            f"{self.done:>{len(str(self.total))}}/{self.total} "
            f"[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {100 * fraction:3.0f}% "
            f"{60 * rate:6.1f} moves/min  ETA {_clock(eta)}  {counts}"
        )


def _clock(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--:--"
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def problem_fingerprint(config: BatchConfig, job: Job) -> tuple[str, str]:
    """(fingerprint, description) of what the moves are solved for: job and planner tables."""
    name = getattr(job, "name", None) or f"{type(job).__module__}.{type(job).__qualname__}"
    text = json.dumps({"job": name, "planner": config.planner}, sort_keys=True, default=str)
    return hashlib.sha1(text.encode()).hexdigest()[:16], f"job {name}"


class _WarmStarts:
    """The solved (or unverified) moves with a trajectory, searched for the nearest."""

    def __init__(self, directory: Path, radius: float) -> None:
        self.directory = directory
        self.radius = radius
        self.moves: list[BatchMove] = []
        self.paths: list[str] = []
        self.vectors: list[np.ndarray] = []

    def add(self, move: BatchMove, trajectory: str | None) -> None:
        if trajectory is not None:
            self.moves.append(move)
            self.paths.append(trajectory)
            self.vectors.append(move.vector)

    def nearest(self, move: BatchMove) -> WarmStart | None:
        if not self.moves:
            return None
        distances = np.linalg.norm(np.asarray(self.vectors) - move.vector, axis=1)
        i = int(np.argmin(distances))
        if distances[i] > self.radius:
            return None
        with np.load(self.directory / self.paths[i]) as data:
            trajectory = {name: data[name] for name in data.files}
        seed = self.moves[i]
        return WarmStart(key=seed.key, start=seed.start, goal=seed.goal,
                         distance=float(distances[i]), trajectory=trajectory)


def _precheck(move: BatchMove, check: Callable[[Pose], object]) -> MoveResult | None:
    """An ``unreachable``/``singular`` result when an end pose fails ``check``, else None."""
    for name, pose in (("start", move.start), ("goal", move.goal)):
        try:
            check(pose)
        except WorkspaceError as exc:
            return MoveResult("unreachable", message=f"{name} pose: {exc}")
        except SingularityError as exc:
            return MoveResult("singular", message=f"{name} pose: {exc}")
    return None


def run_batch(
    config: BatchConfig,
    out: str | Path,
    *,
    job: Job | None = None,
    check: Callable[[Pose], object] | None = None,
    executor: Executor | None = None,
    progress: TextIO | None = sys.stderr,
) -> BatchSummary:
    """Run (or resume) a batch, writing results to ``out``.

    Parameters
    ----------
    config : BatchConfig
        The moves and run options.
    out : str or Path
        Output directory: ``results.sqlite``, ``trajectories/``.
    job : Job, optional
        ``job(task) -> MoveResult``; default the one ``config.run.job`` names (built by
        :func:`flexmotion.batch.jobs.build_job`, which also supplies ``check``).
    check : callable, optional
        ``check(pose)`` raising :class:`~flexmotion.errors.WorkspaceError` or
        :class:`~flexmotion.errors.SingularityError` (``robot.check_pose``); moves that fail
        it are recorded without being run.
    executor : Executor, optional
        Default: the one ``config.run`` names with ``config.run.worker_count`` workers.
    progress : text stream or None
        Where the progress bar goes; None for silence.

    Returns
    -------
    BatchSummary

    Raises
    ------
    ConfigError
        When ``out`` holds results of a different problem, damaged results, trajectories
        without results, or an option is bad.
    OutputError
        When another batch runs on ``out`` (the directory is locked while one runs).
    """
    start = time.monotonic()
    run = config.run
    if job is None:
        from flexmotion.batch.jobs import build_job

        job, default_check = build_job(config)
        check = check if check is not None else default_check
    out = Path(out)
    reachable = None
    if check is not None:
        reachable = lambda pose: _precheck_pose(check, pose)  # noqa: E731
    moves = generate_moves(config.moves, reachable=reachable)
    with DirectoryLock(out), ResultStore(out) as store:  # one batch per directory
        store.remove_leftovers()
        store.claim(*problem_fingerprint(config, job))
        store.add_moves(moves)
        todo = store.todo(moves, retry_failed=run.retry_failed)
        skipped = len(moves) - len(todo)
        bar = Progress(len(todo), stream=progress)
        runnable: list[BatchMove] = []
        for move in todo:
            result = _precheck(move, check) if check is not None else None
            if result is None:
                runnable.append(move)
            else:
                store.record(move, result)
                bar.update(result.status)
        prechecked = len(todo) - len(runnable)
        if run.worker_count > 1 and run.warm_start == "none" and hasattr(job, "cost"):
            # Longest first (Graham's LPT rule, SIAM J. Appl. Math. 17, 1969: within 4/3 of
            # the best finish): a batch should not end on one long move while the other
            # workers idle. Warm starts keep the given order (they follow solved neighbours).
            runnable.sort(key=job.cost, reverse=True)
        warm = _WarmStarts(out, run.warm_start_radius)
        if run.warm_start == "nearest":
            for status in HAS_TRAJECTORY:
                for row in store.rows(status=status):
                    warm.add(_row_move(row), row["trajectory"])
        used_warm = 0

        def tasks() -> Iterator[Task]:
            nonlocal used_warm
            for move in runnable:
                seed = warm.nearest(move) if run.warm_start == "nearest" else None
                used_warm += seed is not None
                yield Task(move=move, time_limit=run.time_limit,
                           hard_timeout=run.hard_timeout, warm_start=seed)

        if executor is None:
            executor = make_executor(run.executor, min(run.worker_count, max(1, len(runnable))),
                                     ray_address=run.ray_address)
        interrupted = False
        ran = 0
        results = executor.run(tasks(), job) if runnable else iter(())
        try:
            for task, result in results:
                path = _save_trajectory(out, task.move, result)
                store.record(task.move, result, trajectory=path,
                             warm_start=task.warm_start.key if task.warm_start else None)
                if result.status in HAS_TRAJECTORY and run.warm_start == "nearest":
                    warm.add(task.move, path)
                ran += 1
                bar.update(result.status)
        except KeyboardInterrupt:
            interrupted = True
        finally:
            if hasattr(results, "close"):
                results.close()  # stops the workers now, whatever interrupted the loop
        counts = store.counts()
    return BatchSummary(
        total=len(moves), skipped=skipped, ran=ran, prechecked=prechecked, counts=counts,
        wall_time=time.monotonic() - start, warm_started=used_warm, interrupted=interrupted,
    )


def _precheck_pose(check, pose: Pose) -> bool:
    try:
        check(pose)
    except (WorkspaceError, SingularityError):
        return False
    return True


def _row_move(row: dict) -> BatchMove:
    return BatchMove(
        key=row["key"], index=row["idx"],
        start=(row["start_x"], row["start_y"], row["start_phi"]),
        goal=(row["goal_x"], row["goal_y"], row["goal_phi"]),
    )


def _save_trajectory(out: Path, move: BatchMove, result: MoveResult) -> str | None:
    """Write the result's trajectory (atomically); its path relative to ``out``, or None."""
    if not result.trajectory:
        return None
    relative = f"{TRAJECTORY_DIR}/{move.key}.npz"
    write_trajectory(out / relative, result.trajectory)
    return relative
