"""When the per-point Functions run compiled, and which compile: the policy over
:mod:`flexmotion.ocp.compiled`'s cache and background compiles.

:class:`Library` is the state that ``transcription`` (per problem structure) and the
simulations keep: compiled, being compiled in the background, or not compilable; and, for the
two tiers, whether the optimised one is cached, being compiled, or still to start.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from flexmotion.ocp.compiled import BackgroundCompile, cache_key, load_cached, start_compile

__all__ = ["Library"]


class Library:
    """The compiled copy of one tuple of per-point Functions, as far as it has got.

    ``transcription`` keeps one per problem structure. :meth:`functions` returns the compiled
    Functions when they are wanted and can be had, else None (use the originals).

    Two tiers, as a JIT has them: the first compile on a machine uses the quick ``flags``; a
    later process that finds that library cached, once it builds a mesh worth compiling,
    also compiles the ``upgrade`` flags in the background (the same C, the same numbers,
    faster code), takes them for the meshes it builds once they are ready, and leaves them
    for the processes after it — waiting for them at its exit if need be (up to
    ``compiled.UPGRADE_EXIT_WAIT``; not after a Ctrl-C), so the compile lands once.
    """

    def __init__(self, functions: Sequence[ca.Function]):
        self.originals = tuple(functions)
        self.compiled: tuple[ca.Function, ...] | None = None  # () once they cannot be
        self.pending: BackgroundCompile | None = None
        self.upgrading: BackgroundCompile | None = None
        self._key: str | None = None
        self._upgrade_key: str | None = None
        self._upgradable = False  # the quick tier came from the cache, no upgrade started

    def functions(
        self, *, worth: bool, prefetch: bool, compiler: str | None, flags: Sequence[str],
        upgrade: Sequence[str] | None = None,
    ) -> tuple[ca.Function, ...] | None:
        """The compiled Functions, or None.

        Parameters
        ----------
        worth : bool
            Compile now (or wait for a background compile) if nothing is cached.
        prefetch : bool
            If not ``worth`` and nothing is cached: start a background compile, return None.
        compiler : str or None
            Path of the C compiler (None: nothing is compiled or loaded).
        flags : sequence of str
        upgrade : sequence of str, optional
            The optimised tier's flags: loaded when cached, else compiled in the background
            when the ``flags`` library came from the cache and ``worth`` holds.
        """
        if self.upgrading is not None and self.upgrading.done():
            better, self.upgrading = self.upgrading.result(), None
            self.compiled = better or self.compiled
        if self.compiled is None and compiler is not None:
            if self._key is None:
                self._key = cache_key(self.originals, compiler=compiler, flags=flags)
                if upgrade:
                    self._upgrade_key = cache_key(self.originals, compiler=compiler,
                                                  flags=upgrade)
            pending = self.pending
            if pending is None:
                best = load_cached(self.originals, self._upgrade_key) \
                    if self._upgrade_key else None
                self.compiled = best or load_cached(self.originals, self._key)
                self._upgradable = best is None and self.compiled is not None \
                    and self._upgrade_key is not None
            if self.compiled is None:
                if worth or (pending is not None and pending.done()):
                    if pending is None:
                        pending = start_compile(
                            self.originals, compiler=compiler, flags=flags, key=self._key
                        )
                    self.compiled, self.pending = pending.result() or (), None
                elif pending is None and prefetch:
                    self.pending = start_compile(
                        self.originals, compiler=compiler, flags=flags, key=self._key
                    )
        if worth and self._upgradable:  # a mesh worth compiling: the plan is a long one
            self._upgradable = False
            self.upgrading = start_compile(
                self.originals, compiler=compiler, flags=upgrade, key=self._upgrade_key,
                finish_at_exit=True,
            )
        return self.compiled or None
