"""The allocator policy of flexmotion's own processes, observed through the kernel's counters.

A freed 64 MB block is served with mmap by glibc's default and unmapped at free: allocating
and touching it again faults every page in afresh (the kernel's minor-fault count, from
``getrusage``). With :func:`flexmotion.allocator.keep_freed_memory` the second allocation
reuses the first one's pages: next to no faults. Each case runs in a fresh interpreter; the
``flexmotion`` command and a local batch worker must apply the policy, a program that merely
imports flexmotion must not.
"""

from __future__ import annotations

import inspect
import platform
import subprocess
import sys

import pytest

from flexmotion.batch.executors import ProcessPool
from flexmotion.batch.moves import BatchMove, move_key
from flexmotion.batch.results import MoveResult, Task

pytestmark = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
    reason="the policy is glibc's mallopt")

#: Doubles in the test block (64 MB: above glibc's largest mmap threshold, 32 MiB).
BLOCK = 8_000_000
#: The second allocation of a kept block faults in at most this share of the first's pages.
KEPT_SHARE = 0.02
#: Without the policy it faults in at least this share again.
UNMAPPED_SHARE = 0.5


def fault_counts(block_size: int) -> list[int]:
    """Minor faults of allocating, touching and freeing a block twice, in this process."""
    import resource

    import numpy as np

    counts = []
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        block = np.ones(block_size)
        block.sum()
        del block
        counts.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return counts


#: The same measurement as a script for a fresh interpreter.
_MEASURE = inspect.getsource(fault_counts) + f"print(*fault_counts({BLOCK}))\n"


def _faults(prelude: str) -> tuple[int, int]:
    """(faults of the first, of the second allocation) in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", prelude + _MEASURE], capture_output=True,
                          text=True, check=True)
    first, second = (int(v) for v in done.stdout.split()[-2:])
    return first, second


def fault_job(task):
    """A batch job that reports its worker's fault counts (module level: workers import it)."""
    first, second = fault_counts(BLOCK)
    return MoveResult("solved", t_f=1.0, verification={"first": first, "second": second})


def test_glibc_default_faults_a_freed_large_block_in_again():
    first, second = _faults("")
    assert first > 100 and second >= UNMAPPED_SHARE * first


def test_kept_freed_memory_is_reused_without_faults():
    first, second = _faults("from flexmotion.allocator import keep_freed_memory\n"
                            "assert keep_freed_memory()\n")
    assert first > 100 and second <= KEPT_SHARE * first


def test_the_command_applies_the_policy_and_an_import_does_not():
    as_command = "import sys\nsys.argv[0] = 'flexmotion'\nimport flexmotion.cli\n"
    first, second = _faults(as_command)
    assert second <= KEPT_SHARE * first
    first, second = _faults("import flexmotion.cli, flexmotion.planning\n")
    assert second >= UNMAPPED_SHARE * first


def test_a_local_batch_worker_applies_the_policy():
    move = BatchMove(key=move_key((0.18, 0.1, 0.0), (0.2, 0.1, 0.0)), index=0,
                     start=(0.18, 0.1, 0.0), goal=(0.2, 0.1, 0.0))
    task = Task(move=move, time_limit=30.0, hard_timeout=120.0)
    ((_, result),) = list(ProcessPool(1).run(iter([task]), fault_job))
    assert result.status == "solved"
    assert result.verification["second"] <= KEPT_SHARE * result.verification["first"]
