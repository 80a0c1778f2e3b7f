"""The collocation mesh: how [t0, tf] is split into intervals and how many LGR points each has.

A mesh is immutable; refinement returns a new :class:`Mesh`. Positions are normalised: the
time horizon is s ∈ [0, 1] with t = t0 + (tf - t0)·s, so the same mesh serves any time span.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from flexmotion.errors import ConfigError
from flexmotion.ocp import collocation

__all__ = ["Mesh"]

FRACTION_SUM_TOL = 1e-9  # |Σ fractions - 1| accepted before renormalising exactly.
MAX_INTERVALS = 100_000  # Mesh.uniform refuses more (10⁵ intervals: millions of NLP rows)


@dataclass(frozen=True)
class Mesh:
    """Multi-interval LGR mesh.

    Parameters
    ----------
    fractions : sequence of float, shape (n_intervals,)
        Interval widths as fractions of the horizon, each > 0, summing to 1.
    degrees : sequence of int, shape (n_intervals,)
        Number of LGR collocation points N_k ≥ 1 in each interval (the state polynomial
        has degree N_k).

    Notes
    -----
    Nodes are numbered globally: interval k owns collocation points ``offsets[k]`` …
    ``offsets[k] + N_k - 1``, and its state polynomial also uses node ``offsets[k] + N_k``,
    the first point of the next interval (or the final node). Sharing that node is what
    makes the state continuous without extra constraints.
    """

    fractions: tuple[float, ...]
    degrees: tuple[int, ...]

    def __post_init__(self):
        fractions = np.asarray(self.fractions, dtype=float).ravel()
        degrees = tuple(self.degrees)
        if fractions.size == 0:
            raise ConfigError("`fractions` must hold at least one interval, got none")
        if len(degrees) != fractions.size:
            raise ConfigError(
                f"`degrees` must have one entry per interval ({fractions.size}), "
                f"got {len(degrees)}: {degrees!r}"
            )
        if not np.all(np.isfinite(fractions)) or np.any(fractions <= 0):
            raise ConfigError(f"`fractions` must all be finite and > 0, got {fractions!r}")
        total = float(fractions.sum())
        if abs(total - 1.0) > FRACTION_SUM_TOL:
            raise ConfigError(f"`fractions` must sum to 1, got sum {total!r}")
        for d in degrees:
            if isinstance(d, bool) or not isinstance(d, int | np.integer) or d < 1:
                raise ConfigError(f"`degrees` must be integers ≥ 1, got {degrees!r}")
        object.__setattr__(self, "fractions", tuple((fractions / total).tolist()))
        object.__setattr__(self, "degrees", tuple(int(d) for d in degrees))

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def uniform(cls, intervals: int, degree: int) -> Mesh:
        """``intervals`` equal intervals with ``degree`` LGR points each."""
        if isinstance(intervals, bool) or not isinstance(intervals, int) or intervals < 1:
            raise ConfigError(f"`intervals` must be an integer ≥ 1, got {intervals!r}")
        if intervals > MAX_INTERVALS:  # refuse before allocating millions of tuples
            raise ConfigError(f"`intervals` must be at most {MAX_INTERVALS:,} (an NLP that "
                              f"size would not fit in memory), got {intervals!r}")
        return cls(fractions=(1.0 / intervals,) * intervals, degrees=(degree,) * intervals)

    @classmethod
    def from_breakpoints(cls, breakpoints, degrees) -> Mesh:
        """Mesh from increasing breakpoints in [0, 1] (first 0, last 1).

        Parameters
        ----------
        breakpoints : array_like, shape (n_intervals + 1,)
        degrees : int or sequence of int, shape (n_intervals,)
        """
        b = np.asarray(breakpoints, dtype=float).ravel()
        if b.size < 2 or abs(b[0]) > FRACTION_SUM_TOL or abs(b[-1] - 1) > FRACTION_SUM_TOL:
            raise ConfigError(f"`breakpoints` must run from 0 to 1, got {b!r}")
        if np.any(np.diff(b) <= 0):
            raise ConfigError(f"`breakpoints` must be strictly increasing, got {b!r}")
        if isinstance(degrees, int | np.integer):
            degrees = (int(degrees),) * (b.size - 1)
        return cls(fractions=tuple(np.diff(b).tolist()), degrees=tuple(degrees))

    def halved(self) -> Mesh:
        """This mesh with every interval split in two halves of the same degree."""
        ends = self.breakpoints
        middles = 0.5 * (ends[:-1] + ends[1:])
        return Mesh.from_breakpoints(np.sort(np.concatenate([ends, middles])),
                                     np.repeat(self.degrees, 2))

    # -- sizes --------------------------------------------------------------------------------
    @property
    def n_intervals(self) -> int:
        """Number of intervals."""
        return len(self.degrees)

    @property
    def n_points(self) -> int:
        """Number of collocation points Σ N_k (where dynamics and path constraints hold)."""
        return sum(self.degrees)

    @property
    def n_nodes(self) -> int:
        """Number of state nodes: the collocation points plus the final point."""
        return self.n_points + 1

    @cached_property
    def offsets(self) -> np.ndarray:
        """Index of each interval's first node, shape (n_intervals + 1,); the last is n_points."""
        return np.concatenate([[0], np.cumsum(self.degrees)]).astype(int)

    # -- positions ----------------------------------------------------------------------------
    @cached_property
    def breakpoints(self) -> np.ndarray:
        """Interval ends in [0, 1], shape (n_intervals + 1,)."""
        b = np.concatenate([[0.0], np.cumsum(self.fractions)])
        b[-1] = 1.0
        return b

    @cached_property
    def nodes(self) -> np.ndarray:
        """All node positions s ∈ [0, 1], shape (n_nodes,): LGR points of each interval + 1."""
        parts = [
            self.breakpoints[k] + self.fractions[k] * (collocation.lgr_nodes(n) + 1.0) / 2.0
            for k, n in enumerate(self.degrees)
        ]
        return np.concatenate([*parts, [1.0]])

    @cached_property
    def point_interval(self) -> np.ndarray:
        """Interval index of each collocation point, shape (n_points,)."""
        return np.repeat(np.arange(self.n_intervals), self.degrees)

    @cached_property
    def quadrature_weights(self) -> np.ndarray:
        """Weights on the collocation points for ∫₀¹ g(s) ds, shape (n_points,); sum to 1."""
        return np.concatenate(
            [
                f / 2.0 * collocation.lgr_weights(n)
                for f, n in zip(self.fractions, self.degrees, strict=True)
            ]
        )

    def interval_nodes(self, k: int) -> slice:
        """Slice of the N_k + 1 nodes that carry interval k's state polynomial."""
        if not 0 <= k < self.n_intervals:
            raise ConfigError(f"`k` must be in [0, {self.n_intervals}), got {k!r}")
        return slice(int(self.offsets[k]), int(self.offsets[k + 1]) + 1)

    def locate(self, s) -> np.ndarray:
        """Interval index containing each normalised position ``s`` (clipped to [0, 1])."""
        s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
        k = np.searchsorted(self.breakpoints, s, side="right") - 1
        return np.clip(k, 0, self.n_intervals - 1)

    def __repr__(self) -> str:
        if len(set(self.degrees)) == 1 and np.allclose(self.fractions, self.fractions[0]):
            return f"Mesh.uniform(intervals={self.n_intervals}, degree={self.degrees[0]})"
        fr = ", ".join(f"{f:.4g}" for f in self.fractions)
        return f"Mesh(fractions=({fr}), degrees={self.degrees})"
