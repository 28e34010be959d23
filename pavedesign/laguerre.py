"""Discrete Laguerre networks (paper Eq. 26-30, Wang 2009 Section 3.1).

The discrete Laguerre functions :math:`l_1(k), \\dots, l_N(k)` are the impulse
responses of the network of Eq. 26,

.. math::
    \\Gamma_i(z) = \\frac{\\sqrt{1-a^2}}{1 - a z^{-1}}
    \\left(\\frac{z^{-1} - a}{1 - a z^{-1}}\\right)^{i-1},

and their vector :math:`L(k) = [l_1(k), \\dots, l_N(k)]^T` obeys the difference
equation :math:`L(k+1) = A_l L(k)` (Eq. 28) from :math:`L(0)` (Eq. 30).  They are
orthonormal over :math:`k = 0 \\dots \\infty`.

Differences from the paper's print (Wang, 2009, Eq. 3.9-3.10 is followed):

- Eq. 29: the fourth row of the first column of :math:`A_l` is printed :math:`a^2`; it is
  :math:`a^2 \\beta` with :math:`\\beta = 1 - a^2` (row ``i`` of column 1 is
  :math:`(-a)^{i-2} \\beta` for ``i >= 2``).  With the printed value the functions are not
  orthonormal (see ``tests/test_laguerre.py``).
- Eq. 30 is kept: :math:`L(0) = \\sqrt{\\beta}\\,[1, -a, a^2, \\dots, (-a)^{N-1}]^T` (the
  print's spacing ``[1 - a a^2 ...]`` is read as the alternating powers of ``a``).
- The paper allows :math:`0 \\le a \\le 1`; ``a = 1`` gives :math:`\\beta = 0` (all
  functions vanish), so the admissible range is :math:`0 \\le a < 1`.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .checks import check_laguerre_parameters
from .errors import DesignError

__all__ = ["check_laguerre_parameters", "laguerre_network", "laguerre_sequences"]


def laguerre_network(a: float, N: int) -> tuple[np.ndarray, np.ndarray]:
    """State-space form of the discrete Laguerre network (Eq. 28-30).

    Parameters
    ----------
    a
        Pole of the network, ``0 <= a < 1`` (the paper uses 0.5).
    N
        Number of Laguerre functions (``N >= 1``; the paper uses 5).

    Returns
    -------
    A_l : numpy.ndarray
        ``(N, N)`` lower-triangular Toeplitz matrix of Eq. 29 (corrected as in Wang 2009):

        .. math::
            A_l = \\begin{bmatrix}
            a & 0 & 0 & \\cdots & 0 \\\\
            \\beta & a & 0 & \\cdots & 0 \\\\
            -a\\beta & \\beta & a & \\cdots & 0 \\\\
            a^2\\beta & -a\\beta & \\beta & \\cdots & 0 \\\\
            \\vdots & & & \\ddots & \\vdots \\\\
            (-a)^{N-2}\\beta & (-a)^{N-3}\\beta & \\cdots & \\beta & a
            \\end{bmatrix}, \\qquad \\beta = 1 - a^2 .
    L0 : numpy.ndarray
        ``(N,)`` initial vector of Eq. 30,
        :math:`L(0) = \\sqrt{\\beta}\\,[1, -a, a^2, \\dots, (-a)^{N-1}]^T`.

    Raises
    ------
    DesignError
        When ``a`` is outside ``[0, 1)`` or ``N < 1``.

    Notes
    -----
    With ``a = 0`` the network is a shift register: ``l_i(k) = delta(k - i + 1)``, the
    pulse parameterisation of classical DMPC (Wang 2009, Section 3.1.3).
    """
    a, N = check_laguerre_parameters(a, N)
    beta = 1.0 - a * a
    powers = (-a) ** np.arange(N)
    first_col = np.empty(N)
    first_col[0] = a
    first_col[1:] = beta * powers[: N - 1]
    A_l = np.zeros((N, N))
    for j in range(N):
        A_l[j:, j] = first_col[: N - j]
    L0 = math.sqrt(beta) * powers
    return A_l, L0


def laguerre_sequences(a: float, N: int, n_samples: int) -> np.ndarray:
    """The Laguerre functions :math:`l_i(k)` for ``k = 0 .. n_samples - 1`` (Eq. 27-28).

    Parameters
    ----------
    a, N
        Pole and number of functions, see :func:`laguerre_network`.
    n_samples
        Number of samples (``>= 1``).

    Returns
    -------
    numpy.ndarray
        ``(n_samples, N)``; row ``k`` is :math:`L(k)^T`, computed by the recursion

        .. math:: L(k+1) = A_l L(k).
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, numbers.Integral):
        raise DesignError(f"n_samples = {n_samples!r} must be an integer >= 1")
    if n_samples < 1:
        raise DesignError(f"n_samples = {n_samples!r} must be >= 1")
    A_l, L0 = laguerre_network(a, N)
    out = np.empty((int(n_samples), N))
    out[0] = L0
    At = A_l.T
    for k in range(1, int(n_samples)):
        np.dot(out[k - 1], At, out=out[k])
    return out
