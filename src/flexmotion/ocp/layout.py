"""Where each quantity sits in the LGR NLP's decision vector, and the scales it is divided by.

Split from :mod:`flexmotion.ocp.transcription`, which builds the NLP on this layout (the
names stay importable from there).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Layout", "Scales"]


@dataclass(frozen=True)
class Layout:
    """Where each quantity sits in the decision vector w (length ``size``).

    w = [t0, tf, p (n_p), vec(X) (n_x·n_nodes), vec(V) (n_x·n_points), vec(U) (n_u·n_points)],
    column-major, so each node's values are contiguous. V is present only when ``lifted``
    (implicit dynamics, or explicit dynamics nonlinear in the states; see
    :func:`transcribe`); otherwise it has no entries, :meth:`pack` ignores the ``v`` it is
    given and :meth:`unpack` returns V with 0 columns.
    """

    n_x: int
    n_u: int
    n_p: int
    n_nodes: int
    n_points: int
    lifted: bool = True

    @property
    def n_v_points(self) -> int:
        """Columns of V in w: n_points when lifted, else 0."""
        return self.n_points if self.lifted else 0

    @property
    def p(self) -> slice:
        return slice(2, 2 + self.n_p)

    @property
    def x(self) -> slice:
        start = 2 + self.n_p
        return slice(start, start + self.n_x * self.n_nodes)

    @property
    def v(self) -> slice:
        start = self.x.stop
        return slice(start, start + self.n_x * self.n_v_points)

    @property
    def u(self) -> slice:
        start = self.v.stop
        return slice(start, start + self.n_u * self.n_points)

    @property
    def size(self) -> int:
        return self.u.stop

    def unpack(self, w) -> dict:
        """Split w into t0, tf (float), p (n_p,), x (n_x, n_nodes), v, u (·, n_points)."""
        w = np.asarray(w, dtype=float).ravel()
        return {
            "t0": float(w[0]),
            "tf": float(w[1]),
            "p": w[self.p].copy(),
            "x": w[self.x].reshape(self.n_nodes, self.n_x).T.copy(),
            "v": w[self.v].reshape(self.n_v_points, self.n_x).T.copy(),
            "u": w[self.u].reshape(self.n_points, self.n_u).T.copy(),
        }

    def pack(self, t0, tf, p, x, v, u) -> np.ndarray:
        """Inverse of :meth:`unpack`; returns w, shape (size,). ``v`` is ignored unless lifted."""
        v = np.asarray(v, dtype=float)
        v = v.reshape(self.n_x, self.n_points) if self.lifted else np.zeros((self.n_x, 0))
        return np.concatenate(
            [
                [float(t0), float(tf)],
                np.asarray(p, dtype=float).ravel(),
                np.asarray(x, dtype=float).reshape(self.n_x, self.n_nodes).T.ravel(),
                v.T.ravel(),
                np.asarray(u, dtype=float).reshape(self.n_u, self.n_points).T.ravel(),
            ]
        )

    def index(self, name: str) -> np.ndarray:
        """Positions in w of X (n_x, n_nodes), V or U (·, n_points) as an index array."""
        sl, rows, cols = {
            "x": (self.x, self.n_x, self.n_nodes),
            "v": (self.v, self.n_x, self.n_v_points),
            "u": (self.u, self.n_u, self.n_points),
        }[name]
        return np.arange(sl.start, sl.stop).reshape(cols, rows).T


@dataclass(frozen=True)
class Scales:
    """Scales fixed at build time (the NLP sees value / scale)."""

    time: float
    x: np.ndarray  # (n_x,)
    v: np.ndarray  # (n_x,) state derivatives (used only when V is lifted)
    u: np.ndarray  # (n_u,)
    p: np.ndarray  # (n_p,)
    dynamics: np.ndarray  # (n_x,) rows of r (used only when V is lifted)
    path: np.ndarray  # (n_g,) over all path constraints stacked
    boundary: np.ndarray  # (n_b,)
    objective: float

    def variables(self, layout: Layout) -> np.ndarray:
        """Scale of every entry of w, shape (layout.size,)."""
        return layout.pack(
            self.time,
            self.time,
            self.p,
            np.repeat(self.x[:, None], layout.n_nodes, axis=1),
            np.repeat(self.v[:, None], layout.n_points, axis=1),
            np.repeat(self.u[:, None], layout.n_points, axis=1),
        )
