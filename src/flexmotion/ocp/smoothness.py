"""Smoothness of a state polynomial from the decay of its Legendre coefficients (pure NumPy).

The indicator that steers :mod:`flexmotion.ocp.refine` between raising an interval's degree
(p) and splitting it (h). It is the exponential decay rate of the Legendre coefficients of the
state polynomial, the hp-steering test of Houston & Süli (CMAME 194, 2005), used here for the
role nonsmoothness detection plays in Liu, Hager & Rao (J. Franklin Inst. 352, 2015) and
Darby, Hager & Rao (OCAM 32, 2011): an analytic function on the interval has
``|a_n| ~ C exp(-sigma n)``, a kink, a jump or a layer much thinner than the interval gives a
small fitted ``sigma``.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre

from flexmotion.errors import ConfigError
from flexmotion.ocp.collocation import support_points

__all__ = [
    "DECAY_FLOOR",
    "DECAY_MIN_DEGREE",
    "RESOLVED_DECAY",
    "decay_rate",
    "legendre_coefficients",
]

DECAY_TAIL_FRACTION = 0.5  # fit the decay over the upper half of the coefficients
DECAY_MIN_TAIL = 2  # ... but over at least this many of them
RESOLVED_DECAY = np.inf  # decay rate reported when the tail is below the noise floor
DECAY_FLOOR = 0.1  # Legendre coefficients below DECAY_FLOOR * tolerance * (1 + max|x|) are zero
DECAY_MIN_DEGREE = 6  # below this many points the decay fit is too short to judge smoothness


def legendre_coefficients(values: np.ndarray) -> np.ndarray:
    """Legendre coefficients of the state polynomial through the support points.

    Parameters
    ----------
    values : ndarray, shape (n_rows, n + 1)
        Values at ``support_points(n)``, one row per state.

    Returns
    -------
    ndarray, shape (n_rows, n + 1)
        ``a_0 .. a_n`` with ``x(tau) = sum a_k P_k(tau)`` (exact interpolation).
    """
    values = np.atleast_2d(np.asarray(values, dtype=float))
    n = values.shape[1] - 1
    if n < 1:
        raise ConfigError(f"`values` needs at least 2 columns (n + 1 support points), got {n + 1}")
    vandermonde = legendre.legvander(support_points(n), n)  # (n + 1, n + 1)
    return np.linalg.solve(vandermonde, values.T).T


def decay_rate(coefficients: np.ndarray, *, floor: np.ndarray | float) -> np.ndarray:
    """Fitted exponential decay rate ``sigma`` of ``|a_k| ~ C exp(-sigma k)`` per row.

    The fit is a least-squares line through ``log max(|a_k|, |a_k+1|)`` (the pair envelope,
    so odd or even functions are not mistaken for slow decay) over the upper half of the
    coefficients (at least two). Coefficients below ``floor`` are raised to it, so rounding
    noise does not pass for slow decay; a row whose whole tail is below the floor is resolved
    and gets ``inf``.

    Parameters
    ----------
    coefficients : ndarray, shape (n_rows, n + 1)
    floor : float or ndarray, shape (n_rows,)
        Absolute magnitude below which a coefficient counts as zero.

    Returns
    -------
    ndarray, shape (n_rows,)
        ``sigma`` per row; large means smooth, ``<~ 0.5`` means a kink, jump or steep layer.
    """
    magnitude = np.abs(np.atleast_2d(coefficients))
    # Envelope of consecutive pairs: odd or even functions have every other coefficient zero.
    envelope = np.maximum(magnitude[:, :-1], magnitude[:, 1:])
    n_rows, n_env = envelope.shape
    tail = min(n_env, max(DECAY_MIN_TAIL, int(np.ceil(DECAY_TAIL_FRACTION * n_env))))
    k = np.arange(n_env - tail, n_env, dtype=float)
    floor = np.broadcast_to(np.asarray(floor, dtype=float), (n_rows,))
    rates = np.full(n_rows, RESOLVED_DECAY)
    for row in range(n_rows):
        values = envelope[row, -tail:]
        if np.all(values <= floor[row]):
            continue
        logs = np.log(np.maximum(values, floor[row]))
        rates[row] = -np.polyfit(k, logs, 1)[0]
    return rates
