"""State-space Lyapunov MRAC of the second-order model (finding 3 of the audit).

The paper's second-order derivation does not close (``mrac2.paper``: a ``-e e''``
term remains).  The textbook design that does (``mrac_ss.lyapunov``: ``dV/dt = -e^T Q e``)
works on the state :math:`x = (y - y_0, \\dot y)` of Eq. 8 and the state
:math:`x_m = (y_m - y_0, \\dot y_m)` of the reference model Eq. 7 / 22:

.. math::
    u = u_0 + K_x^T x + K_r (r - y_0) + K_0,\\qquad e = x - x_m,\\qquad
    A_m^T P + P A_m = -Q,

    \\dot K_x = -\\Gamma_x x\\, e^T P B\\,\\mathrm{sgn}(b),\\quad
    \\dot K_r = -\\gamma_r (r - y_0)\\, e^T P B\\,\\mathrm{sgn}(b),\\quad
    \\dot K_0 = -\\gamma_0\\, e^T P B\\,\\mathrm{sgn}(b),

with :math:`B = (0, 1)^T` and the bias :math:`K_0` for constant input disturbances.
Only the load is measured, so :math:`\\dot y` comes from a filtered derivative,
:math:`\\tau \\ddot y_f + \\dot y_f = \\dot y`, discretised by backward Euler:

.. math:: \\dot y_{f,k} = \\frac{\\tau\\,\\dot y_{f,k-1} + (y_k - y_{k-1})}{\\tau + \\Delta t}.

The sampled implementation (reference model by exact ZOH, trapezoidal
adaptation, gradient frozen while the valve saturates, switching sigma-modification,
box projection, clipped output,
hold-last-voltage fallback) is the one of :class:`pavedesign.mrac.MRAC`.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg

from ..checks import (
    DEFAULT_VALVE_RANGE,
    SignalLimits,
    check_positive,
    check_valve_limits,
    check_vector,
)
from ..errors import SettingsError
from ..loop import Measurement
from ._common import DEFAULT_SIGMA_S, DEFAULT_SS_M0, SampledMRAC, check_bound
from .reference import ReferenceModel, reference_model

__all__ = [
    "DEFAULT_SS_GAMMA",
    "StateSpaceMRAC",
]


#: Default rates (Gamma_x diagonal (2), gamma_r, gamma_0) for signals in t, t/s and V.
DEFAULT_SS_GAMMA: tuple[float, float, float, float] = (0.005, 0.0005, 0.005, 0.005)


class StateSpaceMRAC(SampledMRAC):
    """State-space Lyapunov MRAC with a filtered derivative of the load.

    Parameters
    ----------
    reference
        Reference model (default Table II: ``reference_model(t_s=20, rho=1)``).
    dt
        Sampling time (s).
    gamma_x
        Diagonal of :math:`\\Gamma_x` (two rates, for the load and its derivative).
    gamma_r, gamma_0
        Rates of the reference gain and the bias (0 disables the bias).
    Q
        Positive definite weight of the Lyapunov equation, shape (2, 2) (default I).
    tau
        Time constant of the derivative filter (s).
    sign_b
        Sign of the plant's input gain (+1: more voltage, more load).
    K_init
        Initial ``(K_x1, K_x2, K_r)``.
    K_max
        Half-width of the projection box of ``K_x1, K_x2, K_r``.
    sigma_s, M0
        Switching sigma-modification (Ioannou & Sun 1996, Sec. 8.5.3): a
        parameter that moves more than ``M0`` (scaled to its box) from its initial value
        leaks back at up to ``sigma_s`` (1/s); inside ``M0`` the law is the ideal one.
        ``sigma_s = 0`` disables it.  See docs/mrac.md for the choice.
    sigma
        Leakage of the fixed sigma-modification (1/s), 0 (default) disables it.
    u_min, u_max
        Valve limits (V).
    limits
        Plausible load range and reachable references
        (:meth:`pavedesign.plant.Plant.signal_limits`): an implausible load is a bad
        sample (held, nothing adapted), the reference is clipped to the reachable range
        before it reaches the reference model.  ``None``: only non-finite samples are
        bad, references are not limited.
    name
        Controller name.

    Raises
    ------
    SettingsError
        For invalid settings (non-positive dt or tau, Q not positive definite ...).
    """

    feedback = "output"

    def __init__(
        self,
        reference: ReferenceModel | None = None,
        *,
        dt: float = 0.1,
        gamma_x: tuple[float, float] = DEFAULT_SS_GAMMA[:2],
        gamma_r: float = DEFAULT_SS_GAMMA[2],
        gamma_0: float = DEFAULT_SS_GAMMA[3],
        Q: np.ndarray | None = None,
        tau: float = 2.0,
        sign_b: float = 1.0,
        K_init: tuple[float, float, float] = (0.0, 0.0, 0.0),
        K_max: float = 10.0,
        sigma: float = 0.0,
        sigma_s: float = DEFAULT_SIGMA_S,
        M0: float = DEFAULT_SS_M0,
        u_min: float = DEFAULT_VALVE_RANGE[0],
        u_max: float = DEFAULT_VALVE_RANGE[1],
        limits: SignalLimits | None = None,
        name: str = "mrac_ss",
    ) -> None:
        self.reference = reference_model() if reference is None else reference
        self.dt = check_positive("dt", dt)
        gx = check_vector("gamma_x", gamma_x, 2)
        if np.any(gx < 0):
            raise SettingsError(f"gamma_x = {gamma_x!r} must be two rates >= 0")
        self.Gamma = np.array(
            [
                gx[0],
                gx[1],
                check_positive("gamma_r", gamma_r, allow_zero=True),
                check_positive("gamma_0", gamma_0, allow_zero=True),
            ]
        )
        Q = np.eye(2) if Q is None else np.asarray(Q, dtype=float)
        if Q.shape != (2, 2) or not np.all(np.isfinite(Q)) or not np.allclose(Q, Q.T):
            raise SettingsError(f"Q = {Q.tolist()!r} must be a symmetric finite 2x2 matrix")
        if np.min(np.linalg.eigvalsh(Q)) <= 0:
            raise SettingsError(f"Q = {Q.tolist()!r} must be positive definite")
        self.Q = Q
        #: Solution of A_m^T P + P A_m = -Q.
        self.P = scipy.linalg.solve_continuous_lyapunov(self.reference.A_m.T, -Q)
        self.PB = self.P[:, 1]
        self.tau = check_positive("tau", tau)
        if sign_b not in (1, -1, 1.0, -1.0):
            raise SettingsError(f"sign_b = {sign_b!r} must be +1 or -1")
        self.sign_b = float(sign_b)
        self.sigma = check_positive("sigma", sigma, allow_zero=True)
        self.sigma_s = check_positive("sigma_s", sigma_s, allow_zero=True)
        self.M0 = check_positive("M0", M0)
        self.u_min, self.u_max = check_valve_limits(u_min, u_max)
        init = check_vector("K_init", K_init, 3)
        self.K_max = check_bound(K_max, init, "K_max")
        self.K_init = np.append(init, 0.0)
        self.bound = np.array([self.K_max] * 3 + [self.u_max - self.u_min])
        if self.M0 >= self.K_max:
            raise SettingsError(
                f"M0 = {self.M0!r} must lie below K_max = {self.K_max!r}: the leakage "
                "must start inside the projection box (e.g. M0 = 0.4 K_max)"
            )
        #: where the switching sigma starts, per parameter: M0 scaled to each box
        self.m0 = self.M0 * self.bound / self.K_max
        self._finish_init(limits, name)

    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        """Start at the operating point ``(u0, measurement.y)`` with the filter at rest."""
        self._start(measurement, u0)
        self.K = self.K_init.copy()
        self._y_prev: float | None = None
        self._dy = 0.0
        self._tele = self._telemetry(0.0, 0.0, 0.0, 0.0)

    def step(self, y: float, r: float) -> float:
        """One sample: measured load ``y`` and reference ``r`` (t) in, voltage out (V)."""
        r = self.guard.reference(r)
        y = self.guard.measurement(y)
        bad = not (math.isfinite(y) and math.isfinite(r))
        if self.y0 is None and math.isfinite(y):
            self.y0 = y
        if self._r_prev is not None and self.y0 is not None:
            self._advance_reference()
        if bad or self.y0 is None:
            return self._hold(r)
        if self._y_prev is not None:
            self._dy = (self.tau * self._dy + (y - self._y_prev)) / (self.tau + self.dt)
        self._y_prev = y
        rt = r - self.y0
        x = np.array([y - self.y0, self._dy])
        e = x - self.x_m
        s = float(e @ self.PB)
        phi = np.array([x[0], x[1], rt, 1.0])
        g = -self.Gamma * phi * s * self.sign_b
        self.K, sat, frozen = self._adapt(self.K, self.K_init, g, phi, r)
        self._tele = self._telemetry(float(sat), float(frozen), 0.0, float(e[0]))
        return self._u

    def telemetry(self) -> dict[str, float]:
        """``y_m``, ``theta_1`` (= K_r), ``theta_2`` (= -K_x1, so that ``u`` reads
        ``theta_1 r - theta_2 y`` as in :class:`~pavedesign.mrac.MRAC`), ``k_x2``,
        ``theta_0`` (= K_0), ``dy_f`` (filtered derivative, t/s), ``e``, ``saturated``,
        ``frozen``, ``fallback`` as floats."""
        return dict(self._tele, **self.guard.telemetry())

    def _telemetry(self, saturated: float, frozen: float, fallback: float, e: float) -> dict:
        y_m = (self.y0 if self.y0 is not None else 0.0) + self.x_m[0]
        return {
            "y_m": float(y_m),
            "theta_1": float(self.K[2]),
            "theta_2": float(-self.K[0]),
            "k_x2": float(self.K[1]),
            "theta_0": float(self.K[3]),
            "dy_f": float(self._dy),
            "e": float(e),
            "saturated": float(saturated),
            "frozen": float(frozen),
            "fallback": float(fallback),
        }
