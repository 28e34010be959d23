"""Second-order fit of the plant from its open-loop step response (paper Eq. 8).

The paper states that the open-loop response shows that a second-order model
:math:`\\ddot y + a_1 \\dot y + a_0 y = b u` (Eq. 8) describes the plant, and sets
the adaptation gains through ``b`` (Table II: :math:`\\gamma_1/b = 5`,
:math:`\\gamma_2/b = 1`).  :func:`fit_second_order` identifies ``a_1, a_0, b`` by least
squares from a simulated open-loop step (:func:`pavedesign.openloop.open_loop_step`):
first a linear equation-error fit on numerically differentiated data (a start),
then an output-error fit (``scipy.optimize.least_squares``) that minimises the
difference between the measured step response and the step response of Eq. 8.
The fit error is reported: on the corrected plant the step response is dominated by
a lightly damped mode at 19.7 rad/s plus a second one at 41.3 rad/s, which one
second-order model cannot hold both of.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ..errors import DesignError
from ..openloop import open_loop_step
from ..plant import Plant

__all__ = [
    "SecondOrderFit",
    "TABLE_II_RATES",
    "fit_second_order",
    "fit_step_response",
    "second_order_step",
]


#: Table II: gamma_1/b and gamma_2/b, the rates of the adaptation laws Eq. 20-21.
TABLE_II_RATES: tuple[float, float] = (5.0, 1.0)


@dataclass(frozen=True)
class SecondOrderFit:
    """Least-squares fit of Eq. 8 to an open-loop step response.

    Attributes
    ----------
    a_1, a_0, b
        Coefficients of Eq. 8 (1/s, 1/s^2, output unit/(V s^2)).
    t
        Sample times of the step response (s).
    y
        Measured response, deviation from the initial equilibrium.
    y_fit
        Step response of the fitted Eq. 8.
    v0, v1
        Valve voltage before and after the step (V).
    output
        Output name (``"load_t"``: total load in tonne-force).
    """

    a_1: float
    a_0: float
    b: float
    t: np.ndarray
    y: np.ndarray
    y_fit: np.ndarray
    v0: float
    v1: float
    output: str = "load_t"

    @property
    def dc_gain(self) -> float:
        """Static gain :math:`b/a_0` (output unit per V)."""
        return self.b / self.a_0

    @property
    def w_n(self) -> float:
        """Natural frequency :math:`\\sqrt{a_0}` (rad/s)."""
        return math.sqrt(self.a_0)

    @property
    def zeta(self) -> float:
        """Damping ratio :math:`a_1 / (2 \\sqrt{a_0})`."""
        return self.a_1 / (2.0 * math.sqrt(self.a_0))

    @property
    def rms_error(self) -> float:
        """Root-mean-square of ``y - y_fit`` (output unit)."""
        return float(np.sqrt(np.mean((self.y - self.y_fit) ** 2)))

    @property
    def max_error(self) -> float:
        """Largest ``|y - y_fit|`` (output unit)."""
        return float(np.max(np.abs(self.y - self.y_fit)))

    @property
    def relative_error(self) -> float:
        """``rms_error`` divided by the size of the static step (fraction)."""
        return self.rms_error / abs(self.dc_gain * (self.v1 - self.v0))

    @property
    def r_squared(self) -> float:
        """Coefficient of determination of the fit."""
        ss = np.sum((self.y - self.y.mean()) ** 2)
        return float(1.0 - np.sum((self.y - self.y_fit) ** 2) / ss)

    def paper_gains(self) -> tuple[float, float]:
        """:math:`(\\gamma_1, \\gamma_2) = (5 b, b)`: Table II's gains with this fit's ``b``.

        The adaptation rates of Eq. 20-21 are :math:`\\gamma_1/b = 5` and
        :math:`\\gamma_2/b = 1` (:data:`TABLE_II_RATES`), whatever ``b`` is.
        """
        return TABLE_II_RATES[0] * self.b, TABLE_II_RATES[1] * self.b


def second_order_step(a_1: float, a_0: float, b: float, t: np.ndarray, du: float) -> np.ndarray:
    r"""Step response of Eq. 8 from rest for an input step ``du`` at ``t = 0`` (exact).

    .. math::
        y(t) = \frac{b\,\Delta u}{a_0}\left(1 + \frac{p_2 e^{p_1 t} - p_1 e^{p_2 t}}
        {p_1 - p_2}\right),\qquad p_{1,2} \text{ roots of } s^2 + a_1 s + a_0
    """
    t = np.asarray(t, dtype=float)
    k = b * du / a_0
    disc = complex(a_1 * a_1 - 4.0 * a_0) ** 0.5
    if abs(disc) < 1e-9 * max(1.0, abs(a_1)):  # critically damped
        p = -a_1 / 2.0
        return k * (1.0 - (1.0 - p * t) * np.exp(p * t))
    p1, p2 = (-a_1 + disc) / 2.0, (-a_1 - disc) / 2.0
    return k * (1.0 + ((p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)).real)


def fit_second_order(
    plant: Plant,
    *,
    v0: float | None = None,
    v1: float | None = None,
    t_end: float = 60.0,
    dt: float = 0.005,
    output: str = "load_t",
) -> SecondOrderFit:
    """Identify :math:`a_1, a_0, b` of Eq. 8 from the plant's open-loop step response.

    Parameters
    ----------
    plant
        The plant (Eq. 6).
    v0, v1
        Valve voltage before and after the step (V); defaults: the voltages of a
        0.5 t and a 4 t static load (the paper's step).
    t_end, dt
        Length and sampling of the recorded response (s).
    output
        Measured output.

    Returns
    -------
    SecondOrderFit

    Notes
    -----
    Output-error least squares over the samples :math:`t_k`:

    .. math::
        \\min_{a_1, a_0, b} \\sum_k \\left(y(t_k) - y_{\\mathrm{Eq.8}}(t_k; a_1, a_0, b)\\right)^2,
        \\qquad \\ddot y + a_1 \\dot y + a_0 y = b\\,\\Delta u,

    started from the linear equation-error fit
    :math:`\\ddot y_k = -a_1 \\dot y_k - a_0 y_k + b\\,\\Delta u`.
    """
    if v0 is None:
        v0 = plant.voltage_for_load(0.5, output) if output == "load_t" else 0.0
    if v1 is None:
        v1 = plant.voltage_for_load(4.0, output) if output == "load_t" else 12.0
    if v1 == v0:
        raise DesignError(f"v1 = v0 = {v0!r} V: the step must change the valve voltage")
    resp = open_loop_step(plant, v0=v0, v1=v1, t_end=t_end, dt=dt, output=output)
    return fit_step_response(resp.t, resp.y - resp.y[0], v0, v1, output)


def fit_step_response(
    t: np.ndarray, y: np.ndarray, v0: float, v1: float, output: str = "load_t"
) -> SecondOrderFit:
    """Least-squares fit of Eq. 8 to a recorded step response (see :func:`fit_second_order`).

    Parameters
    ----------
    t
        Sample times (s), starting at the step.
    y
        Response as deviation from the initial equilibrium.
    v0, v1
        Valve voltage before and after the step (V).
    output
        Name of the measured output.

    Returns
    -------
    SecondOrderFit
    """
    t = np.array(t, dtype=float)
    y = np.array(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape or t.size < 10 or not np.all(np.isfinite(y)):
        raise DesignError(
            f"t and y must be finite 1-D arrays of equal length >= 10, got {t.shape}, {y.shape}"
        )
    if not np.all(np.diff(t) > 0):
        raise DesignError("t must increase strictly")
    if v1 == v0:
        raise DesignError(f"v1 = v0 = {v0!r} V: the step must change the valve voltage")
    t = t - t[0]
    du = v1 - v0
    # Equation-error start from central differences.
    yd = np.gradient(y, t)
    ydd = np.gradient(yd, t)
    Phi = np.column_stack([-yd, -y, np.full_like(y, du)])
    start, *_ = np.linalg.lstsq(Phi, ydd, rcond=None)
    a1_0 = max(start[0], 1e-3)
    a0_0 = max(start[1], 1e-3)
    b_0 = start[2] if start[2] != 0 else a0_0 * (y[-1] / du)
    scale = np.array([a1_0, a0_0, abs(b_0)])

    def residual(p: np.ndarray) -> np.ndarray:
        a1, a0, b = p * scale
        return second_order_step(a1, a0, b, t, du) - y

    sol = scipy.optimize.least_squares(
        residual, np.array([1.0, 1.0, np.sign(b_0)]), bounds=([0.0, 1e-9, -np.inf], np.inf)
    )
    a1, a0, b = (float(v) for v in sol.x * scale)
    y_fit = second_order_step(a1, a0, b, t, du)
    t.setflags(write=False)
    y.setflags(write=False)
    y_fit.setflags(write=False)
    return SecondOrderFit(a1, a0, b, t, y, y_fit, float(v0), float(v1), output)
