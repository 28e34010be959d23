"""Closed-loop simulation (issue 9, task 3) with scipy and python-control.

The unconstrained incremental DMPC law of :func:`pavedesign.sim.batch.simulate_batch`,

.. math::
    u(k) = u(k-1) - K_x (x(k) - x(k-1)) - K_y (C x(k) - r(k)),\\qquad
    x(k+1) = A x(k) + B u(k) + w,\\quad w = E d_{nom},

is, while the valve clamp is inactive, the linear system with state
:math:`\\xi = [x(k);\\ x(k-1);\\ u(k-1)]` and inputs :math:`[r(k);\\ 1]`
(:func:`closed_loop_lti`).  The peers simulate it one run at a time in a Python loop:
:func:`scipy.signal.dlsim` and :func:`control.forced_response`.  The runner checks that
no run of the batch was clamped, so the answers are the same.
"""

from __future__ import annotations

import numpy as np

from . import require

__all__ = ["closed_loop_lti", "dlsim_runs", "forced_response_runs"]


def closed_loop_lti(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, w: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed loop of the incremental law as ``(Acl, Bcl, Ccl, Dcl)``.

    Parameters
    ----------
    A, B, C
        Discrete plant ``(n, n)``, ``(n,)``, ``(n,)``.
    w
        Constant disturbance term ``E d_nom`` ``(n,)``.
    K
        ``[K_x, K_y]`` ``(n + 1,)``.

    Returns
    -------
    Acl, Bcl, Ccl, Dcl
        With :math:`g = -(K_x + K_y C)`:

        .. math::
            A_{cl} = \\begin{bmatrix} A + B g & B K_x & B \\\\ I & 0 & 0 \\\\
            g & K_x & 1 \\end{bmatrix},\\quad
            B_{cl} = \\begin{bmatrix} B K_y & w \\\\ 0 & 0 \\\\ K_y & 0 \\end{bmatrix},

        outputs ``[y; u]``: :math:`C_{cl} = [[C, 0, 0], [g, K_x, 1]]`,
        :math:`D_{cl} = [[0, 0], [K_y, 0]]`.
    """
    n = A.shape[0]
    Kx, Ky = K[:n], float(K[n])
    g = -(Kx + Ky * C)
    Acl = np.zeros((2 * n + 1, 2 * n + 1))
    Acl[:n, :n] = A + np.outer(B, g)
    Acl[:n, n : 2 * n] = np.outer(B, Kx)
    Acl[:n, 2 * n] = B
    Acl[n : 2 * n, :n] = np.eye(n)
    Acl[2 * n, :n] = g
    Acl[2 * n, n : 2 * n] = Kx
    Acl[2 * n, 2 * n] = 1.0
    Bcl = np.zeros((2 * n + 1, 2))
    Bcl[:n, 0] = B * Ky
    Bcl[:n, 1] = w
    Bcl[2 * n, 0] = Ky
    Ccl = np.zeros((2, 2 * n + 1))
    Ccl[0, :n] = C
    Ccl[1] = Acl[2 * n]
    Dcl = np.array([[0.0, 0.0], [Ky, 0.0]])
    return Acl, Bcl, Ccl, Dcl


def _xi0(x0: np.ndarray, u0: float) -> np.ndarray:
    return np.concatenate([x0, x0, [u0]])


def dlsim_runs(
    A, B, C, w, Ks: np.ndarray, r: np.ndarray, x0: np.ndarray, u0: float, dt: float
) -> np.ndarray:
    """Outputs ``y`` ``(R, T)`` of ``R`` runs, one :func:`scipy.signal.dlsim` call per run."""
    signal = require("scipy.signal", "scipy")
    T = r.size
    v = np.column_stack([r, np.ones(T)])
    xi0 = _xi0(x0, u0)
    out = np.empty((Ks.shape[0], T))
    for i, K in enumerate(Ks):
        Acl, Bcl, Ccl, Dcl = closed_loop_lti(A, B, C, w, K)
        _, yout, _ = signal.dlsim((Acl, Bcl, Ccl, Dcl, dt), v, x0=xi0)
        out[i] = yout[:, 0]
    return out


def forced_response_runs(
    A, B, C, w, Ks: np.ndarray, r: np.ndarray, x0: np.ndarray, u0: float, dt: float
) -> np.ndarray:
    """Outputs ``y`` ``(R, T)``, one :func:`control.forced_response` call per run."""
    ct = require("control")
    T = r.size
    t = np.arange(T) * dt
    v = np.vstack([r, np.ones(T)])
    xi0 = _xi0(x0, u0)
    out = np.empty((Ks.shape[0], T))
    for i, K in enumerate(Ks):
        sys = ct.ss(*closed_loop_lti(A, B, C, w, K), dt)
        resp = ct.forced_response(sys, T=t, U=v, X0=xi0)
        out[i] = np.asarray(resp.outputs)[0]
    return out
