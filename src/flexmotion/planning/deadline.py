"""A move's budget: when its IPOPT solves are stopped, on the CPU and the wall clock.

A move that cannot be planned must end with its reason in bounded time, never by a caller's
kill: :class:`~flexmotion.planning.planner.Planner` checks its :class:`Deadline` in IPOPT's
iteration callback and between its steps.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

__all__ = ["MOVE_CPU_BUDGET", "Deadline"]

#: CPU seconds (this process's) one move may spend before its IPOPT solves are stopped
#: (IPOPT's iteration callback returns "stop"): a move that cannot be planned then ends with
#: the last converged mesh and a one-line reason, never by a wall-time kill. Measured on the
#: 2-core machine (one BLAS thread): verified moves of benchmarks/workspace.py took
#: 17–69 s (median ~30 s); the outliers that did not finish crept through 300-iteration
#: solves on 950–1000-point meshes at 1–2 s per iteration (> 400 s).
MOVE_CPU_BUDGET = 180.0


@dataclass(frozen=True)
class Deadline:
    """When a move's budget runs out, on two clocks (``math.inf``: never).

    Attributes
    ----------
    cpu : float
        ``time.process_time()`` of this process (the CPU budget).
    wall : float
        ``time.monotonic()`` (a caller's wall-time limit, e.g. a batch worker's, so the
        plan ends with its reason before the caller's kill).
    """

    cpu: float = math.inf
    wall: float = math.inf

    def passed(self) -> bool:
        """Whether either clock is past its deadline."""
        return time.process_time() > self.cpu or time.monotonic() > self.wall

    def what_ran_out(self, cpu_budget: float) -> str:
        """The budget that ran out, in words: the CPU budget (of ``cpu_budget`` s) or the
        wall-time limit."""
        if time.process_time() > self.cpu:
            return f"CPU budget ({cpu_budget:g} s)"
        return "wall-time limit"
