"""Executors run tasks; they decide nothing.

The runner decides which moves to run, in which order and from which warm start; an executor
only takes tasks from the runner's iterator when it has a free worker, runs
:func:`~flexmotion.batch.results.execute` on them and yields ``(task, result)`` as results
arrive. Tasks are pulled lazily, so the runner can pick each warm start from the results it
has recorded so far.

Two executors share that contract:

- :class:`ProcessPool` (the default): ``workers`` long-lived local processes (``spawn``, so a
  worker is a clean interpreter whatever the parent has loaded). A worker that dies gives a
  ``crashed`` result for its move and is replaced; a worker that does not answer within the
  task's hard timeout is killed (``timeout``) and replaced.
- :class:`RayExecutor`: the same on Ray (an existing cluster, or a local instance), one Ray
  task per move, at most one in flight per CPU, cancelled with ``force=True`` at the hard
  timeout.
"""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from typing import Protocol

from flexmotion.allocator import keep_freed_memory
from flexmotion.batch.results import Job, MoveResult, Task, execute
from flexmotion.errors import ConfigError

__all__ = ["Executor", "ProcessPool", "RayExecutor", "make_executor", "ray_unavailable_reason"]

#: Seconds to wait for a worker to exit after kill() before giving up on it.
JOIN_TIMEOUT_S = 5.0
#: Seconds a new worker may take to start (interpreter, imports) before its first task's
#: hard-timeout clock starts anyway; a loaded machine can need tens of seconds.
STARTUP_GRACE_S = 300.0
#: What a pool worker sends when it takes up a task.
_STARTED = "started"


class Executor(Protocol):
    """What the runner needs from an executor."""

    workers: int

    def run(self, tasks: Iterator[Task], job: Job) -> Iterator[tuple[Task, MoveResult]]:
        """Run every task pulled from ``tasks``; yield each with its result as it finishes."""
        ...


# --------------------------------------------------------------------------------------------
# Local process pool
# --------------------------------------------------------------------------------------------


def _worker_main(conn: Connection, job: Job) -> None:
    """Loop of one pool worker: receive a task, send back its result, until told to stop."""
    # Ctrl-C goes to the whole process group; the parent decides what happens, the worker
    # must not die with a traceback in the middle of a result.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    keep_freed_memory()  # a process of ours: reuse freed memory (flexmotion.allocator)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the parent is gone
            return
        if task is None:
            return
        try:
            conn.send(_STARTED)  # the parent's hard-timeout clock starts now
            result = execute(job, task)
            conn.send(result)
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Slot:
    process: multiprocessing.process.BaseProcess
    conn: Connection
    task: Task | None = None
    deadline: float = float("inf")


class ProcessPool:
    """A pool of local worker processes.

    Parameters
    ----------
    workers : int
        Number of worker processes (≥ 1).
    start_method : {"spawn", "forkserver", "fork"}
        How workers start; ``spawn`` (default) gives clean interpreters.
    """

    def __init__(self, workers: int, *, start_method: str = "spawn") -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"`workers` must be an integer ≥ 1, got {workers!r}")
        methods = multiprocessing.get_all_start_methods()
        if start_method not in methods:
            raise ConfigError(f"`start_method` must be one of {methods}, got {start_method!r}")
        self.workers = workers
        self._context = multiprocessing.get_context(start_method)

    def _spawn(self, job: Job) -> _Slot:
        parent, child = self._context.Pipe(duplex=True)
        process = self._context.Process(target=_worker_main, args=(child, job), daemon=True)
        try:
            process.start()
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            parent.close()
            raise ConfigError(
                f"the job {job!r} cannot be sent to a worker process ({exc}); a job must be "
                "picklable: a module-level function or an instance of a module-level class"
            ) from exc
        finally:
            child.close()
        return _Slot(process=process, conn=parent)

    @staticmethod
    def _stop(slot: _Slot, *, kill: bool) -> None:
        if kill:
            slot.process.kill()
        else:
            try:
                slot.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        slot.process.join(JOIN_TIMEOUT_S)
        if slot.process.is_alive():
            slot.process.kill()
            slot.process.join(JOIN_TIMEOUT_S)
        slot.conn.close()

    def run(self, tasks: Iterator[Task], job: Job) -> Iterator[tuple[Task, MoveResult]]:
        """Run tasks on the pool; see :class:`Executor`."""
        tasks = iter(tasks)
        slots: list[_Slot] = []
        exhausted = False
        try:
            while True:
                # Fill idle workers (start them on first use, so small batches start few).
                while not exhausted and (len(slots) < self.workers
                                         or any(s.task is None for s in slots)):
                    task = next(tasks, None)
                    if task is None:
                        exhausted = True
                        break
                    slot = next((s for s in slots if s.task is None), None)
                    if slot is None:
                        slot = self._spawn(job)
                        slots.append(slot)
                    slot.conn.send(task)
                    # Until the worker says it started, allow for its start-up as well.
                    slot.task = task
                    slot.deadline = time.monotonic() + task.hard_timeout + STARTUP_GRACE_S
                busy = [s for s in slots if s.task is not None]
                if not busy:
                    return
                timeout = max(0.0, min(s.deadline for s in busy) - time.monotonic())
                ready = set(wait([s.conn for s in busy] + [s.process.sentinel for s in busy],
                                 timeout=timeout))
                for slot in busy:
                    outcome = self._collect(slot, ready)
                    if outcome is None:
                        continue
                    task, result, alive = outcome
                    slot.task, slot.deadline = None, float("inf")
                    if not alive:
                        slots.remove(slot)
                    yield task, result
        finally:
            for slot in slots:
                self._stop(slot, kill=slot.task is not None)

    def _collect(self, slot: _Slot, ready: set) -> tuple[Task, MoveResult, bool] | None:
        """The finished task of ``slot`` with its result and whether the worker lives on."""
        task = slot.task
        if slot.conn in ready:
            try:
                message = slot.conn.recv()
                if message == _STARTED:
                    slot.deadline = time.monotonic() + task.hard_timeout
                    if not slot.conn.poll():
                        return None
                    message = slot.conn.recv()
                return task, message, True
            except (EOFError, OSError):
                pass  # died while answering: fall through to the crash report
        elif slot.process.sentinel not in ready:
            if time.monotonic() < slot.deadline:
                return None
            self._stop(slot, kill=True)
            return task, MoveResult(
                "timeout",
                message=f"killed by the parent after the hard timeout of "
                f"{task.hard_timeout:g} s (the worker did not stop at `batch.time_limit`)",
            ), False
        slot.process.join(JOIN_TIMEOUT_S)
        code = slot.process.exitcode
        slot.conn.close()
        how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
        return task, MoveResult(
            "crashed", message=f"the worker process (pid {slot.process.pid}) died ({how})"
        ), False


# --------------------------------------------------------------------------------------------
# Ray
# --------------------------------------------------------------------------------------------


def ray_unavailable_reason() -> str | None:
    """None when Ray can be imported, else why not (for messages and test skips)."""
    try:
        import ray  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means "not usable"
        return (f"Ray is not usable ({type(exc).__name__}: {exc}); install it with "
                "`pip install 'flexmotion[ray]'`")
    return None


class RayExecutor:
    """Run tasks as Ray tasks.

    Parameters
    ----------
    workers : int
        Tasks in flight at once; with a local instance also its CPU count.
    address : str, optional
        Ray cluster address (``"auto"``, ``"ray://host:10001"``, ...). Without one,
        ``RAY_ADDRESS`` from the environment is used if set, else a local Ray instance with
        ``workers`` CPUs is started (and shut down when the run ends).
    """

    def __init__(self, workers: int, *, address: str | None = None) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"`workers` must be an integer ≥ 1, got {workers!r}")
        reason = ray_unavailable_reason()
        if reason is not None:
            raise ConfigError(f"`--executor ray`: {reason}")
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or None

    def _init(self):
        import ray

        if ray.is_initialized():
            return ray, False
        options = dict(include_dashboard=False, log_to_driver=False)
        if self.address is None:
            ray.init(num_cpus=self.workers, **options)
        else:
            ray.init(address=self.address, **options)
        return ray, True

    def run(self, tasks: Iterator[Task], job: Job) -> Iterator[tuple[Task, MoveResult]]:
        """Run tasks on Ray; see :class:`Executor`."""
        ray, started = self._init()
        from ray.exceptions import GetTimeoutError, RayError, TaskCancelledError

        remote = ray.remote(num_cpus=1, max_retries=0)(execute)
        job_ref = ray.put(job)
        tasks = iter(tasks)
        flight: dict = {}  # ObjectRef -> (task, deadline)
        exhausted = False
        try:
            while True:
                while not exhausted and len(flight) < self.workers:
                    task = next(tasks, None)
                    if task is None:
                        exhausted = True
                        break
                    flight[remote.remote(job_ref, task)] = (task, time.monotonic()
                                                            + task.hard_timeout)
                if not flight:
                    return
                timeout = max(0.0, min(d for _, d in flight.values()) - time.monotonic())
                ready, _ = ray.wait(list(flight), num_returns=1, timeout=timeout)
                now = time.monotonic()
                for ref in list(flight):
                    task, deadline = flight[ref]
                    if ref in ready:
                        try:
                            result = ray.get(ref)
                        except (RayError, GetTimeoutError) as exc:
                            result = MoveResult(
                                "crashed", message=f"the Ray task failed: {type(exc).__name__}: "
                                f"{str(exc).splitlines()[0] if str(exc) else ''}"
                            )
                    elif now >= deadline:
                        ray.cancel(ref, force=True)
                        try:
                            ray.get(ref, timeout=JOIN_TIMEOUT_S)
                        except (RayError, GetTimeoutError, TaskCancelledError):
                            pass
                        result = MoveResult(
                            "timeout",
                            message=f"cancelled by the parent after the hard timeout of "
                            f"{task.hard_timeout:g} s",
                        )
                    else:
                        continue
                    del flight[ref]
                    yield task, result
        finally:
            for ref in flight:
                ray.cancel(ref, force=True)
            if started:
                ray.shutdown()


def make_executor(kind: str, workers: int, *, ray_address: str | None = None) -> Executor:
    """The executor named ``kind`` (``"process"`` or ``"ray"``) with ``workers`` workers."""
    if kind == "process":
        return ProcessPool(workers)
    if kind == "ray":
        return RayExecutor(workers, address=ray_address)
    raise ConfigError(f"`executor` must be one of ('process', 'ray'), got {kind!r}")
