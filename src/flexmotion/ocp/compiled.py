"""Per-point derivative Functions compiled to C once per machine, in the background if asked.

Why this module exists: the refined paper case needs the per-point Jacobian and Hessian in C
(the Hessian over ~470 points takes ~7 ms compiled at -O0 against ~36 ms in CasADi's virtual
machine), and gcc takes 0.6–0.9 s to compile them. CasADi's ``jit`` option compiles again in
every new Python process, on the calling thread, and leaves its object files in the working
directory. Here the C source is generated in-process with :class:`casadi.CodeGenerator`
(~35 ms), compiled by our own ``gcc <flags> -shared -fPIC`` subprocess, and the shared object
kept in a cache directory under a hash of everything that fixes the binary, so that

- a second process loads the cached file (~1 ms) instead of compiling;
- the compile can run while the caller does something else: CasADi calls hold the GIL, so a
  Python thread around ``jit`` would not overlap with IPOPT, while a ``subprocess.Popen`` gcc
  runs on another core (:func:`start_compile`, collected by :meth:`BackgroundCompile.result`).

The cache directory is ``FLEXMOTION_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/flexmotion``,
else ``~/.cache/flexmotion`` (:func:`cache_directory`). The key hashes the Functions'
serialisation, the CasADi version, the compiler's path and ``--version``, the flags and the
platform. gcc writes to a temporary name in the cache directory, which :func:`os.replace`
moves onto the final name: two processes compiling at once both end with a valid file, and a
crash never leaves a half-written library under the final name. The directory keeps the
:data:`MAX_LIBRARIES` most recently used libraries (a load marks one used).

The cache runs code: a library in it is ``dlopen``-ed, and its constructors run at that
moment. So nothing is loaded from a place that someone else could have written to
(docs/hardening.md, "Threat model"): the cache directory must be owned by the user and not
writable by group or others (created 0700; its ancestors owned by the user or root, and not
writable by others unless sticky like /tmp); an entry must be a regular file (not a symbolic
link) owned by the user and not writable by group or others (written 0600); and every
library ends with an HMAC-SHA256 seal over its cache key and bytes, keyed by a random
per-user secret kept in the directory (``.seal-key``, 0600), which only the user can read,
so nobody else can forge it. The checks read the file once; the verified bytes are copied
into this process's private directory and only that copy is loaded, so the file cannot be
swapped between the check and ``dlopen`` (the ownership, permission and seal checks are
:mod:`flexmotion.ocp.cache_trust`'s). A directory or entry that fails the ownership or
permission checks is refused with one warning, and this process compiles into a private
temporary directory instead. A seal that does not match (damage, a truncated library,
which would not fail to load but kill the process with SIGBUS, or a forgery) gets the
library compiled again; the loaded Functions are also compared with the symbolic ones
(sparsity and one evaluation). Nothing here may fail a solve: an unwritable cache directory
falls back to a temporary directory of this process, a missing or failing compiler to
``None`` (the caller keeps CasADi's virtual machine), and a cached file that is damaged or
holds other Functions is compiled again. When to compile, and which tier, is
:class:`flexmotion.ocp.library.Library`'s.
"""

from __future__ import annotations

import atexit
import functools
import hashlib
import itertools
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca
import numpy as np

from flexmotion.ocp.cache_trust import (
    DIRECTORY_MODE,
    FILE_MODE,
    Untrusted,
    check_directory,
    read_entry,
    read_secret,
    seal,
    sealed,
)

# still importable from here, where they were defined before cache_trust
from flexmotion.ocp.cache_trust import SEAL_TAG as SEAL_TAG
from flexmotion.ocp.cache_trust import SECRET_NAME as SECRET_NAME

__all__ = [
    "CACHE_ENV",
    "BackgroundCompile",
    "cache_directory",
    "cache_key",
    "clear_disk_cache",
    "load_cached",
    "start_compile",
]

CACHE_ENV = "FLEXMOTION_CACHE_DIR"  # Environment variable naming the cache directory.
SHARED_FLAGS = ("-shared", "-fPIC")  # Make gcc build a loadable shared object.
LINK_FLAGS = ("-lm",)  # The generated code calls sin, cos, sqrt, …
SUFFIX = ".so"  # Final name of a cached library: <key>.so.
KEY_VERSION = "flexmotion-compiled-2"  # Bump to invalidate every cached file (2: HMAC seal).
VERSION_TIMEOUT = 10.0  # Seconds allowed for `compiler --version`.
STALE_AGE = 86_400.0  # Temporary files older than this (s) were left by a crash: removed.
CHECK_RTOL = 1e-10  # Loaded library against the Functions at one point (same operations).
# Libraries kept per cache directory (0.07–0.9 MB each: a robot's derivatives, its simulation
# functions, one set per perturbed robot a sweep simulates): beyond it, the least recently
# used are deleted when a new one is stored, so a shared home does not fill up.
MAX_LIBRARIES = 256

_PROCESS_DIR: list[Path] = []  # this process's fallback directory, made on first use
#: Seconds an exiting process waits for a running optimised-tier compile
#: (:class:`flexmotion.ocp.library.Library`) before it
#: kills it: -Og of the paper's robot takes ~3 s, once per machine.
UPGRADE_EXIT_WAIT = 15.0
_PENDING: set[BackgroundCompile] = set()  # started, not collected: finished or killed at exit
_WARNED: set[str] = set()
_SECRETS: dict[str, bytes] = {}  # cache directory -> its seal secret, read once
_DISTRUSTED: set[str] = set()  # cache directories refused in this process
_COPIES = itertools.count()  # names of the private copies that are loaded


def cache_directory() -> Path:
    """The directory of the compiled libraries (which need not exist yet).

    Returns
    -------
    Path
        ``$FLEXMOTION_CACHE_DIR`` if set and not empty, else ``$XDG_CACHE_HOME/flexmotion``,
        else ``~/.cache/flexmotion``.
    """
    configured = os.environ.get(CACHE_ENV)
    if configured:
        return Path(configured).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    try:
        base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    except (RuntimeError, KeyError):  # no home directory: this process's temporary one
        return _process_directory()
    return base / "flexmotion"


def clear_disk_cache() -> int:
    """Delete the compiled libraries in :func:`cache_directory`; returns how many.

    Libraries loaded by running processes stay usable (the loader keeps its mapping); the
    hidden temporary files of compiles still running are left alone.
    """
    directory = cache_directory()
    removed = 0
    for path in directory.glob(f"*{SUFFIX}") if directory.is_dir() else ():
        if path.name.startswith("."):
            continue
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    return removed


@functools.cache
def _compiler_version(compiler: str) -> str | None:
    """The output of ``compiler --version``, or None if it does not run."""
    try:
        run = subprocess.run(
            [compiler, "--version"], capture_output=True, text=True, timeout=VERSION_TIMEOUT
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return run.stdout if run.returncode == 0 else None


def cache_key(functions: Sequence[ca.Function], *, compiler: str, flags: Sequence[str]) -> str:
    """Hash of everything that fixes the compiled library of ``functions``.

    Parameters
    ----------
    functions : sequence of casadi.Function
        SX Functions with distinct names (one library holds them all).
    compiler : str
        Path of the C compiler.
    flags : sequence of str
        Compiler flags (besides ``-shared -fPIC``).

    Returns
    -------
    str
        Hex SHA-256 digest; empty if the compiler does not run (nothing can be compiled).
    """
    version = _compiler_version(compiler)
    if version is None:
        return ""
    digest = hashlib.sha256()
    parts = [
        KEY_VERSION,
        ca.__version__,
        os.path.realpath(compiler),
        version,
        *flags,
        *SHARED_FLAGS,
        *LINK_FLAGS,
        platform.system(),
        platform.machine(),
        sys.byteorder,
    ]
    for part in parts:
        digest.update(part.encode() + b"\0")
    for f in functions:
        digest.update(f.serialize().encode() + b"\0")
    return digest.hexdigest()


def _process_directory() -> Path:
    """A private temporary directory of this process (removed at exit)."""
    if not _PROCESS_DIR:
        path = Path(tempfile.mkdtemp(prefix="flexmotion-compiled-"))
        atexit.register(shutil.rmtree, path, ignore_errors=True)
        _PROCESS_DIR.append(path)
    return _PROCESS_DIR[0]


def _warn_once(reason: str, message: str) -> None:
    if reason not in _WARNED:
        _WARNED.add(reason)
        warnings.warn(message, RuntimeWarning, stacklevel=3)


def _probe_point(f: ca.Function) -> list[np.ndarray]:
    """Deterministic inputs of f, away from 0 and 1 (where special cases hide)."""
    return [
        0.3 + 0.55 * np.abs(np.sin(1.0 + np.arange(f.numel_in(i)) * 0.7 + i))
        for i in range(f.n_in())
    ]


def _matches(loaded: ca.Function, reference: ca.Function) -> bool:
    """Same signature, sparsity and values at one point as the Function it was compiled from."""
    if (loaded.n_in(), loaded.n_out()) != (reference.n_in(), reference.n_out()):
        return False
    for i in range(reference.n_in()):
        if loaded.sparsity_in(i) != reference.sparsity_in(i):
            return False
    for i in range(reference.n_out()):
        if loaded.sparsity_out(i) != reference.sparsity_out(i):
            return False
    point = _probe_point(reference)
    got, want = loaded.call(point), reference.call(point)
    return all(
        np.allclose(np.asarray(a), np.asarray(b), rtol=CHECK_RTOL, atol=CHECK_RTOL, equal_nan=True)
        for a, b in zip(got, want, strict=True)
    )


def _secret(directory: Path) -> bytes:
    """The seal secret of a trusted cache directory, read (or made) once per process."""
    name = str(directory)
    if name not in _SECRETS:
        _SECRETS[name] = read_secret(directory)
    return _SECRETS[name]


def _directories() -> list[tuple[Path, bytes]]:
    """The directories to look in and compile into, each with its secret: the cache if it
    can be trusted (made 0700 if missing), then this process's private one if it exists.

    A cache that cannot be made or trusted is reported once, and only the private directory
    (made here) is used."""
    primary = cache_directory()
    found: list[tuple[Path, bytes]] = []
    if str(primary) not in _DISTRUSTED:
        try:
            primary.mkdir(mode=DIRECTORY_MODE, parents=True, exist_ok=True)
            check_directory(primary)
            found.append((primary, _secret(primary)))
        except OSError as exc:
            _refuse(primary, f"is not writable ({exc.strerror or exc})")
        except Untrusted as exc:
            _refuse(primary, f"is refused: {exc}")
    if not found or _PROCESS_DIR:
        private = _process_directory()
        found.append((private, _secret(private)))
    return found


def _refuse(directory: Path, reason: str) -> None:
    _DISTRUSTED.add(str(directory))
    _warn_once(
        "directory",
        f"the compiled-derivative cache {directory} {reason}: compiling into a private "
        "temporary directory (this process only)",
    )


def _intact(path: Path) -> bool:
    """Whether the cache entry at ``path`` carries a valid seal of its directory's secret."""
    try:
        data = read_entry(path)
        secret = _secret(path.parent)
    except (OSError, Untrusted):
        return False
    return data is not None and sealed(data, path.name.removesuffix(SUFFIX), secret)


def _load(path: Path, functions: Sequence[ca.Function], key: str,
          secret: bytes) -> tuple[ca.Function, ...] | None:
    """The Functions from the library at ``path``, or None if there is none, it is damaged
    or forged, does not load or does not match them. Nothing is loaded before the seal is
    checked, and what is loaded is a private copy of the checked bytes."""
    data = read_entry(path)
    if data is None or not sealed(data, key, secret):
        return None
    copy = _process_directory() / f"load-{os.getpid()}-{next(_COPIES)}{SUFFIX}"
    fd = os.open(copy, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, FILE_MODE)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
        loaded = tuple(ca.external(f.name(), str(copy)) for f in functions)
    except RuntimeError:
        return None
    finally:
        _unlink(copy)  # the loader keeps its mapping
    if all(_matches(g, f) for g, f in zip(loaded, functions, strict=True)):
        return loaded
    return None


def load_cached(functions: Sequence[ca.Function], key: str) -> tuple[ca.Function, ...] | None:
    """The compiled ``functions`` if a valid library for ``key`` is cached, else None.

    Looks in the trusted cache directory, then in this process's private directory;
    compiles nothing (a file that does not load is left for :func:`start_compile` to
    replace).
    """
    if not key:
        return None
    for directory, secret in _directories():
        path = directory / f"{key}{SUFFIX}"
        try:
            loaded = _load(path, functions, key, secret)
        except Untrusted as exc:
            _refuse(directory, f"holds an entry that is refused: {exc}")
            continue
        except OSError:
            continue
        if loaded is not None:
            _touch(path)
            return loaded
        if os.path.lexists(path):
            _warn_once(
                "corrupt",
                f"{path} is damaged, not sealed by you or does not hold the expected "
                "functions: it will be compiled again",
            )
    return None


def _launch(command: list[str]) -> subprocess.Popen:
    """Start the compiler (the one place that does; tests count the calls)."""
    return subprocess.Popen(
        command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )


def _remove_stale(directory: Path) -> None:
    """Delete temporary files that a crashed compile left (hidden, older than STALE_AGE)."""
    now = time.time()
    for path in directory.glob(".*.tmp*"):
        try:
            if now - path.stat().st_mtime > STALE_AGE:
                path.unlink()
        except OSError:
            pass


def _touch(path: Path) -> None:
    """Mark a cached library as just used (its modification time orders the eviction)."""
    try:
        os.utime(path)
    except OSError:
        pass


def _keep_recent(directory: Path) -> None:
    """Delete the least recently used libraries beyond :data:`MAX_LIBRARIES` in ``directory``
    (processes that loaded one keep their private copy's mapping)."""
    entries = []
    for path in directory.glob(f"*{SUFFIX}"):
        try:
            if not path.name.startswith("."):
                entries.append((path.stat().st_mtime, path.name, path))
        except OSError:
            continue
    for _, _, path in sorted(entries, reverse=True)[MAX_LIBRARIES:]:
        _unlink(path)


def _unlink(*paths: Path | None) -> None:
    for path in paths:
        if path is not None:
            try:
                path.unlink()
            except OSError:
                pass


class BackgroundCompile:
    """A compile of per-point Functions started by :func:`start_compile`.

    :meth:`result` waits for the compiler, moves its library onto the cache's final name and
    loads it; :meth:`done` says whether waiting would block. A handle that found the library
    already cached, or that could not start a compiler, is done from the start. A process
    forked while the compiler ran does not own it: its :meth:`result` takes the cached library
    if the parent has finished it, else compiles its own.

    Attributes
    ----------
    elapsed : float
        Seconds from the start to the collection (compile or load time; 0 until done).
    """

    def __init__(
        self, functions: Sequence[ca.Function], *, key: str, compiler: str, flags: Sequence[str],
        finish_at_exit: bool = False,
    ):
        self._functions = tuple(functions)
        self._key, self._compiler, self._flags = key, compiler, tuple(flags)
        self._process: subprocess.Popen | None = None
        self._source: Path | None = None
        self._output: Path | None = None
        self._final: Path | None = None
        self._secret = b""
        self._result: tuple[ca.Function, ...] | None = None
        self._finished = not key
        self._retried = False
        self.elapsed = 0.0
        self._started = time.perf_counter()
        self._owner = os.getpid()
        self.finish_at_exit = finish_at_exit  # wait for the compiler at exit (_abandon)
        if key:
            self._result = load_cached(self._functions, key)
            if self._result is not None:
                self._finish()
            else:
                self._start()

    def _start(self) -> None:
        """Write the C source and start gcc on it, in the cache directory if writable."""
        try:
            source = ca.CodeGenerator(f"fm_{self._key[:16]}.c")
            for f in self._functions:
                source.add(f)
            text = source.dump()
        except RuntimeError as exc:  # a Function CasADi cannot generate C for
            _warn_once(
                "codegen",
                f"no C code for the per-point derivatives ({exc}); CasADi's "
                "virtual machine evaluates them",
            )
            self._finish()
            return
        candidates = _directories()
        for n, (directory, secret) in enumerate(candidates):
            try:
                _remove_stale(directory)
                fd, c_path = tempfile.mkstemp(
                    prefix=f".{self._key[:16]}-", suffix=".tmp.c", dir=directory
                )
                self._source = Path(c_path)
                with os.fdopen(fd, "w") as handle:
                    handle.write(text)
                fd, so_path = tempfile.mkstemp(
                    prefix=f".{self._key[:16]}-", suffix=".tmp.so", dir=directory
                )
                os.close(fd)
            except OSError as exc:
                self._cleanup()
                if n == 0 and len(candidates) == 1:  # the trusted cache took no file
                    _refuse(directory, f"is not writable ({exc.strerror or exc})")
                    candidates.append((_process_directory(), _secret(_process_directory())))
                continue
            self._secret = secret
            self._output = Path(so_path)
            self._final = directory / f"{self._key}{SUFFIX}"
            command = [
                self._compiler,
                *self._flags,
                *SHARED_FLAGS,
                "-o",
                so_path,
                c_path,
                *LINK_FLAGS,
            ]
            try:
                self._process = _launch(command)
            except OSError:
                break
            _PENDING.add(self)
            return
        self._cleanup()
        self._finish()

    def _cleanup(self) -> None:
        _unlink(self._source, self._output)
        self._source = self._output = None

    def _finish(self) -> None:
        self._finished = True
        self.elapsed = time.perf_counter() - self._started
        _PENDING.discard(self)

    def done(self) -> bool:
        """True when :meth:`result` would not wait for the compiler."""
        if self._finished or os.getpid() != self._owner:
            return True
        return self._process is not None and self._process.poll() is not None

    def result(self) -> tuple[ca.Function, ...] | None:
        """The compiled Functions (in the order given), or None if they cannot be compiled.

        Waits for the compiler if it still runs. None means: use the Functions as they are
        (CasADi's virtual machine).
        """
        if not self._finished and os.getpid() != self._owner:  # forked: the gcc is not ours
            self._owner, self._source, self._output = os.getpid(), None, None
            self._result = load_cached(self._functions, self._key)
            if self._result is not None:
                self._finish()
            else:
                self._start()
        while not self._finished:
            _, stderr = self._process.communicate()
            ok = self._process.returncode == 0
            if ok:
                try:
                    seal(self._output, self._key, self._secret)
                    os.replace(self._output, self._final)
                    self._output = None
                    _keep_recent(self._final.parent)
                except OSError:
                    ok = False
            self._cleanup()
            if not ok:
                tail = stderr.decode(errors="replace").strip()[-500:]
                _warn_once(
                    "compile",
                    f"compiling the per-point derivatives failed "
                    f"({self._compiler}): {tail or 'no message'}; CasADi's virtual "
                    "machine evaluates them instead",
                )
                self._finish()
                break
            try:
                self._result = _load(self._final, self._functions, self._key, self._secret)
            except (OSError, Untrusted):
                self._result = None
            if self._result is None and not self._retried:
                # the library under the final name does not load or does not match: compile
                # once more (another process may have replaced it meanwhile, or a disk fault)
                self._retried = True
                _warn_once(
                    "reload",
                    f"{self._final} does not load or does not hold the "
                    "expected functions: compiling it again",
                )
                _unlink(self._final)
                self._start()
            else:
                self._finish()
        return self._result

    def _abandon(self) -> None:
        """At exit: keep a finished library for the next process, else stop the compiler —
        after waiting up to :data:`UPGRADE_EXIT_WAIT` s for an optimised tier's compile
        (``finish_at_exit``), unless the process was interrupted: killed, it would start
        again in every short process and never land."""
        if os.getpid() != self._owner:
            return
        if self._process is not None and self._process.poll() is None and self.finish_at_exit:
            from flexmotion.errors import interrupted

            if not interrupted():
                try:
                    self._process.wait(timeout=UPGRADE_EXIT_WAIT)
                except subprocess.TimeoutExpired:
                    pass
        if self._process is not None and self._process.poll() is None:
            self._process.kill()
            self._process.wait()
        elif self._process is not None and self._process.returncode == 0 and self._output:
            try:
                seal(self._output, self._key, self._secret)
                os.replace(self._output, self._final)
                self._output = None
                _keep_recent(self._final.parent)
            except OSError:
                pass
        self._cleanup()


def start_compile(
    functions: Sequence[ca.Function],
    *,
    compiler: str | None,
    flags: Sequence[str],
    key: str | None = None,
    finish_at_exit: bool = False,
) -> BackgroundCompile:
    """Start compiling ``functions`` into one cached library, without waiting.

    Parameters
    ----------
    functions : sequence of casadi.Function
        SX Functions with distinct names.
    compiler : str or None
        Path of the C compiler; None gives a handle whose result is None.
    flags : sequence of str
        Compiler flags, e.g. ``("-O0",)``.
    key : str, optional
        :func:`cache_key` of these arguments, if already computed.
    finish_at_exit : bool
        An exiting process waits up to :data:`UPGRADE_EXIT_WAIT` s for this compile before
        killing it (not after a Ctrl-C).

    Returns
    -------
    BackgroundCompile
        Already done if the library was cached (or no compiler runs); call
        :meth:`BackgroundCompile.result` to wait for it and load it.
    """
    if compiler is None:
        key = ""
    elif key is None:
        key = cache_key(functions, compiler=compiler, flags=flags)
    return BackgroundCompile(functions, key=key, compiler=compiler or "", flags=flags,
                             finish_at_exit=finish_at_exit)


@atexit.register
def _abandon_pending() -> None:
    for pending in list(_PENDING):
        pending._abandon()
