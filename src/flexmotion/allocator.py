"""The C allocator's policy in the processes flexmotion starts itself.

MUMPS allocates the workspace of every KKT factorisation afresh (tens of MB on the refined
meshes, more on long moves) and frees it after. glibc serves a block above its mmap threshold
(at most 32 MiB) with ``mmap`` and unmaps it at ``free``, so every factorisation faults in
fresh pages that the kernel must zero first: on the long refined moves of docs/benchmarks.md
("The allocator") 81 % of the page faults and three quarters of the system time.

:func:`keep_freed_memory` tells glibc to serve large blocks from the heap too and to keep
freed memory for the next allocation (``mallopt``: ``M_MMAP_MAX = 0``, ``M_TRIM_THRESHOLD``
2 GiB): pages are faulted once and reused, and the process's resident memory stays at its
high-water mark instead of going up and down with each factorisation. The ``flexmotion``
command applies it to its own process and every local batch worker at its start; importing
flexmotion changes nothing, so a program that uses the Python API keeps its own allocator
settings (it may call :func:`keep_freed_memory` itself). Other C libraries (musl, macOS) are
left as they are.
"""

from __future__ import annotations

import ctypes
import platform

__all__ = ["keep_freed_memory"]

#: ``mallopt`` parameters (glibc's malloc.h).
M_TRIM_THRESHOLD = -1
M_MMAP_MAX = -4
#: Free memory at the top of the heap kept before glibc returns it to the system (bytes; the
#: largest value ``mallopt``'s int takes).
TRIM_THRESHOLD = 2**31 - 1


def keep_freed_memory() -> bool:
    """Serve large allocations from the heap and keep freed memory (glibc only).

    Returns
    -------
    bool
        True when glibc accepted both settings; False elsewhere (nothing changed).
    """
    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(M_MMAP_MAX, 0)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
