"""Classical DMPC of Wang (2009), chapter 1: pulse-parameterised increments.

The baseline against which the Laguerre design is compared: the decision vector is
:math:`\\Delta U = [\\Delta u(k), \\dots, \\Delta u(k + N_c - 1)]^T` (the paper's Eq. 24)
and the predictions are :math:`Y = F x(k) + \\Phi \\Delta U` (Wang Eq. 1.8-1.9).
Used by the benchmarks (``benchmarks/bench_dmpc_design.py``, design with
``Nc = Np = 120``; ``benchmarks/bench_constrained_step.py``, its QP with 120 variables).
Single input, any number of outputs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import DesignError

__all__ = ["ClassicalDMPC", "classical_dmpc"]


@dataclass(frozen=True, eq=False)
class ClassicalDMPC:
    """Matrices of Wang's classical DMPC (Eq. 1.8-1.12).

    Attributes
    ----------
    F, Phi
        ``(Np n_y, n_e)`` and ``(Np n_y, Nc)``: :math:`Y = F x(k) + \\Phi \\Delta U`.
    H
        :math:`\\Phi^T \\Phi + r_w I` (Hessian of the cost, up to a factor 2).
    K
        ``(1, n_e)`` receding-horizon gain: first row of :math:`H^{-1}\\Phi^T F`.
    Nc, Np, r_w
        Control horizon, prediction horizon, weight.
    """

    F: np.ndarray
    Phi: np.ndarray
    H: np.ndarray
    K: np.ndarray
    Nc: int
    Np: int
    r_w: float


def classical_dmpc(
    Ae: np.ndarray, Be: np.ndarray, Ce: np.ndarray, *, Nc: int, Np: int, r_w: float
) -> ClassicalDMPC:
    """Design the classical DMPC gain on the augmented model (Wang 2009, Section 1.3).

    Parameters
    ----------
    Ae, Be, Ce
        Augmented model (:func:`pavedesign.dmpc.augmented.augmented_model`), one input.
    Nc, Np
        Control and prediction horizons, ``1 <= Nc <= Np``.
    r_w
        Weight of the increments, :math:`\\bar R = r_w I_{N_c}` (> 0).

    Returns
    -------
    ClassicalDMPC

    Notes
    -----
    .. math::
        F = \\begin{bmatrix} C A \\\\ C A^2 \\\\ \\vdots \\\\ C A^{N_p} \\end{bmatrix},\\quad
        \\Phi_{ij} = C A^{i-j} B \\ (i \\ge j),\\quad
        \\Delta U = -(\\Phi^T\\Phi + \\bar R)^{-1} \\Phi^T F\\, x(k)

    with :math:`x(k) = [\\Delta x_m(k); y(k) - r(k)]`.  ``F`` and the Markov parameters
    come from the recursion :math:`h_{m+1} = h_m A`; :math:`\\Phi` is their Toeplitz
    matrix.
    """
    Ae = np.asarray(Ae, float)
    Be = np.asarray(Be, float).reshape(Ae.shape[0], -1)
    Ce = np.asarray(Ce, float).reshape(-1, Ae.shape[0])
    if Be.shape[1] != 1:
        raise DesignError(f"classical_dmpc handles one input; Be has shape {Be.shape}")
    Nc, Np = int(Nc), int(Np)
    if not (1 <= Nc <= Np):
        raise DesignError(f"need 1 <= Nc <= Np, got Nc = {Nc}, Np = {Np}")
    if not (np.isfinite(r_w) and r_w > 0):
        raise DesignError(f"r_w = {r_w!r} must be > 0 and finite")
    q, ne = Ce.shape
    Hrows = np.empty((Np + 1, q, ne))
    Hrows[0] = Ce
    for m in range(1, Np + 1):
        np.dot(Hrows[m - 1], Ae, out=Hrows[m])
    F = Hrows[1:].reshape(Np * q, ne)
    markov = (Hrows[:Np] @ Be)[:, :, 0]  # C A^j B, j = 0 .. Np-1, shape (Np, q)
    Phi = np.zeros((Np * q, Nc))
    for j in range(Nc):
        Phi[j * q :, j] = markov[: Np - j].ravel()
    H = Phi.T @ Phi + r_w * np.eye(Nc)
    gain = scipy.linalg.cho_solve(scipy.linalg.cho_factor(H), Phi.T @ F)
    return ClassicalDMPC(F, Phi, H, gain[:1].copy(), Nc, Np, float(r_w))
