"""Wang's augmented (incremental) model for discrete MPC (Wang 2009, Section 1.2.1).

The paper's Eq. 31-33 predict with "A, B, C" without saying which model they are; the
DMPC it cites (Wang 2009, ch. 1 and 3) predicts with the *augmented* model whose
state is the state increment and the output, which gives integral action and an
offset-free response to constant references and disturbances.
"""

from __future__ import annotations

import numpy as np

from ..errors import DesignError

__all__ = ["augmented_model", "check_plant_matrices"]


def check_plant_matrices(
    Ad: object, Bd: object, Cd: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Validate discrete plant matrices ``(A_m, B_m, C_m)`` and return them as float arrays.

    Parameters
    ----------
    Ad, Bd, Cd
        ``(n, n)``, ``(n, n_u)`` and ``(n_y, n)`` arrays (a 1-D ``Bd`` is one input,
        a 1-D ``Cd`` one output).

    Returns
    -------
    tuple of numpy.ndarray
        Copies with shapes ``(n, n)``, ``(n, n_u)``, ``(n_y, n)``.

    Raises
    ------
    DesignError
        On a wrong shape or a non-finite entry; the message gives the expected shape.
    """
    A = np.array(Ad, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise DesignError(f"Ad has shape {A.shape}; expected a square (n, n) state matrix")
    n = A.shape[0]
    B = np.array(Bd, dtype=float)
    if B.ndim == 1:
        B = B.reshape(n, 1) if B.size == n else B
    if B.ndim != 2 or B.shape[0] != n or B.shape[1] == 0:
        raise DesignError(f"Bd has shape {B.shape}; expected ({n}, n_u) for Ad of shape {A.shape}")
    C = np.array(Cd, dtype=float)
    if C.ndim == 1:
        C = C.reshape(1, n) if C.size == n else C
    if C.ndim != 2 or C.shape[1] != n or C.shape[0] == 0:
        raise DesignError(f"Cd has shape {C.shape}; expected (n_y, {n}) for Ad of shape {A.shape}")
    for name, M in (("Ad", A), ("Bd", B), ("Cd", C)):
        if not np.all(np.isfinite(M)):
            raise DesignError(f"{name} contains NaN or inf; every entry must be finite")
    return A, B, C


def augmented_model(
    Ad: object, Bd: object, Cd: object
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Augmented model with state :math:`x(k) = [\\Delta x_m(k);\\ y(k)]` (Wang Eq. 1.4).

    Parameters
    ----------
    Ad, Bd, Cd
        Discrete plant :math:`x_m(k+1) = A_m x_m(k) + B_m u(k)`, :math:`y = C_m x_m`.

    Returns
    -------
    Ae, Be, Ce : numpy.ndarray
        .. math::
            A_e = \\begin{bmatrix} A_m & 0 \\\\ C_m A_m & I \\end{bmatrix},\\quad
            B_e = \\begin{bmatrix} B_m \\\\ C_m B_m \\end{bmatrix},\\quad
            C_e = \\begin{bmatrix} 0 & I \\end{bmatrix},

        so that :math:`x(k+1) = A_e x(k) + B_e \\Delta u(k)`, :math:`y(k) = C_e x(k)`.
        Shapes ``(n + n_y, n + n_y)``, ``(n + n_y, n_u)``, ``(n_y, n + n_y)``.
    """
    return _augment(*check_plant_matrices(Ad, Bd, Cd))


def _augment(
    A: np.ndarray, B: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`augmented_model` on already validated arrays."""
    n, q = A.shape[0], C.shape[0]
    Ae = np.zeros((n + q, n + q))
    Ae[:n, :n] = A
    Ae[n:, :n] = C @ A
    Ae[n:, n:] = np.eye(q)
    Be = np.vstack([B, C @ B])
    Ce = np.hstack([np.zeros((q, n)), np.eye(q)])
    return Ae, Be, Ce
