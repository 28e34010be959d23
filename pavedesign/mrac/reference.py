"""The MRAC reference model from settling time and damping (paper Eq. 7, 22, 23).

.. math::
    M_R(s) = \\frac{w_n^2}{s^2 + 2\\rho w_n s + w_n^2},\\qquad w_n = \\frac{4.6}{\\rho t_s}

i.e. Eq. 7 with :math:`a_{1m} = 2\\rho w_n`, :math:`a_{0m} = b_m = w_n^2` (unit DC gain).
The paper calls 4.6 the 1 % time constant; that holds for the envelope
:math:`e^{-\\rho w_n t}` of an underdamped response, not for the critically damped
model of Table II (:math:`\\rho = 1`), whose step response
:math:`1 - (1 + w_n t) e^{-w_n t}` needs :math:`w_n t = 5.83` to stay within 2 %:
with :math:`t_s = 20` s the model settles (2 %) in 25.4 s, not 20 s.
:meth:`ReferenceModel.settling_time` reports the true figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..checks import check_reference_model, check_sampling_time
from ..metrics import settling_time as _settling_time

__all__ = [
    "ReferenceModel",
    "reference_model",
]


@dataclass(frozen=True)
class ReferenceModel:
    """Second-order reference model of Eq. 7 / Eq. 22 in companion form.

    State :math:`x_m = (y_m, \\dot y_m)`,
    :math:`\\dot x_m = A_m x_m + B_m r`, :math:`y_m = C_m x_m`.

    Attributes
    ----------
    t_s
        Design settling time of Eq. 23 (s).
    rho
        Damping ratio.
    w_n
        Natural frequency :math:`4.6/(\\rho t_s)` (rad/s).
    """

    t_s: float
    rho: float
    w_n: float

    @property
    def a_1m(self) -> float:
        """Coefficient :math:`a_{1m} = 2 \\rho w_n` of Eq. 7 (1/s)."""
        return 2.0 * self.rho * self.w_n

    @property
    def a_0m(self) -> float:
        """Coefficient :math:`a_{0m} = w_n^2` of Eq. 7 (1/s^2)."""
        return self.w_n**2

    @property
    def b_m(self) -> float:
        """Input gain :math:`b_m = w_n^2` of Eq. 7 (unit DC gain)."""
        return self.w_n**2

    @property
    def A_m(self) -> np.ndarray:
        """Companion matrix :math:`[[0, 1], [-a_{0m}, -a_{1m}]]`."""
        return np.array([[0.0, 1.0], [-self.a_0m, -self.a_1m]])

    @property
    def B_m(self) -> np.ndarray:
        """Input vector :math:`[0, b_m]^T`, shape (2,)."""
        return np.array([0.0, self.b_m])

    def discretize(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH of the model over one sample (r held constant).

        Returns
        -------
        (A_d, B_d)
            ``x_m(k+1) = A_d x_m(k) + B_d r(k)``; ``A_d`` (2, 2), ``B_d`` (2,).
        """
        dt = check_sampling_time(dt)  # type: ignore[assignment]
        big = np.zeros((3, 3))
        big[:2, :2] = self.A_m
        big[:2, 2] = self.B_m
        phi = scipy.linalg.expm(big * dt)
        return phi[:2, :2], phi[:2, 2]

    def step_response(self, t: np.ndarray) -> np.ndarray:
        """Unit step response :math:`y_m(t)` at the times ``t`` (s), exact."""
        t = np.asarray(t, dtype=float)
        wn, z = self.w_n, self.rho
        if abs(z - 1.0) < 1e-12:
            return 1.0 - (1.0 + wn * t) * np.exp(-wn * t)
        if z > 1.0:
            s = math.sqrt(z * z - 1.0)
            p1, p2 = -wn * (z - s), -wn * (z + s)
            return 1.0 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)
        wd = wn * math.sqrt(1.0 - z * z)
        return 1.0 - np.exp(-z * wn * t) * (np.cos(wd * t) + z * wn / wd * np.sin(wd * t))

    def settling_time(self, band: float = 0.02) -> float:
        """True settling time of the step response into ``±band`` (s)."""
        t = np.linspace(0.0, 20.0 * self.t_s, 200001)
        return float(
            _settling_time(t, self.step_response(t), y_final=1.0, y_initial=0.0, band=band)
        )


def reference_model(t_s: float = 20.0, rho: float = 1.0) -> ReferenceModel:
    """The reference model of Eq. 22-23 from settling time and damping (Table II defaults).

    Parameters
    ----------
    t_s
        Settling time of Eq. 23 in s (Table II: 20 s).
    rho
        Damping ratio (Table II: 1, critically damped).

    Returns
    -------
    ReferenceModel

    Raises
    ------
    DesignError
        When ``t_s`` or ``rho`` is not a positive finite number.

    Notes
    -----
    .. math:: w_n = \\frac{4.6}{\\rho\\, t_s}
    """
    t_s, rho = check_reference_model(t_s, rho)
    return ReferenceModel(t_s, rho, 4.6 / (rho * t_s))
