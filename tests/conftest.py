"""Test-session set-up: compiled derivatives go to a temporary cache, not the user's.

flexmotion compiles per-point derivatives into ``$FLEXMOTION_CACHE_DIR`` (default
``~/.cache/flexmotion``, :mod:`flexmotion.ocp.compiled`). The suite points it at a directory of
its own, so that running the tests neither writes to the home directory nor depends on what an
earlier run left there (each session compiles what it needs once, ~0.6 s per problem).
Subprocesses (the CLI tests) inherit the variable.
"""

from __future__ import annotations

import os

# One BLAS thread, as `make test` sets, also for a bare `pytest`: with OpenBLAS's threads
# MUMPS sums in another order, and iterate-sensitive checks (the fishing refinement's NLP
# count) move. Before NumPy and CasADi load their OpenBLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import shutil  # noqa: E402
import tempfile  # noqa: E402

from flexmotion.ocp.compiled import CACHE_ENV  # noqa: E402

_created: list[str] = []


def pytest_configure(config):
    directory = tempfile.mkdtemp(prefix="flexmotion-test-cache-")
    _created.append(directory)
    os.environ[CACHE_ENV] = directory


def pytest_unconfigure(config):
    for directory in _created:
        shutil.rmtree(directory, ignore_errors=True)
