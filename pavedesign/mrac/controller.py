"""The paper's MRAC (Eq. 9, 10, 18-21) with the sign that makes the Lyapunov proof close.

Control law, error and adaptation (Lyapunov rule of Section II.B, corrected sign of
Eq. 9, see ``pavedesign verify``: ``mrac1.consistent`` holds, ``mrac1.paper_sign``
does not), written in deviations from the operating point :math:`(u_0, y_0)` at which
the run starts, plus an adaptive bias :math:`\\theta_0`:

.. math::
    u = u_0 + \\theta_1 (r - y_0) - \\theta_2 (y - y_0) + \\theta_0,\\qquad e = y - y_m,

    \\dot\\theta_1 = -\\gamma_1 (r - y_0) e,\\quad
    \\dot\\theta_2 = \\gamma_2 (y - y_0) e,\\quad
    \\dot\\theta_0 = -\\gamma_0 e,

i.e. :math:`\\dot\\theta = -\\Gamma \\varphi e` with :math:`\\varphi = (r - y_0, -(y - y_0), 1)`
and :math:`\\Gamma = \\mathrm{diag}(\\gamma_1, \\gamma_2, \\gamma_0)`.  Here
:math:`\\gamma_1, \\gamma_2` are the rates of Eq. 18-19, which Eq. 20-21 write as
:math:`\\gamma_1/b, \\gamma_2/b` (Table II: 5 and 1).

Why deviations: Eq. 8 has no offset, but the plant has one (-0.0144 t at 0 V, the
pump term of Eq. 6) and runs start at a load (0.5 t), not at rest.  The plant is
affine, so deviations from an equilibrium obey Eq. 8 exactly; the reference model
starts at the measured load :math:`y_0` and the start is bumpless around :math:`u_0`.
The bias :math:`\\theta_0` (the Lyapunov law for a constant input disturbance)
absorbs disturbances (pump flow, external force) that would otherwise need
:math:`r \\ne y_0` for :math:`\\theta_1` to compensate.

Sampled implementation (``step`` at :math:`t_k`):

1. the reference model advances by its exact ZOH over one sample with
   :math:`r(t_{k-1})` held;
2. the adaptation integrates over :math:`[t_{k-1}, t_k]` with the **trapezoidal
   rule** on the sampled products (causal: both samples are known at :math:`t_k`),

   .. math::
       \\theta_k = \\theta_{k-1} - \\tfrac{\\Delta t}{2}\\Gamma(\\varphi_{k-1} e_{k-1}
       + \\varphi_k e_k) - \\Delta t\\,\\sigma(\\theta_{k-1} - \\theta(0));

3. **anti-windup for theta**: while the law with :math:`\\theta_{k-1}` lies beyond a
   valve limit, the gradient term is dropped and only the leakage acts;
4. **robust modification**: the switching sigma-modification (Ioannou & Sun 1996,
   Sec. 8.5.3; :func:`~pavedesign.mrac._common.switching_sigma`) pulls a parameter that
   has moved more than :math:`M_0` back to :math:`\\theta(0)`, then **projection** onto
   the box :math:`|\\theta_{1,2}| \\le \\theta_{max}`, :math:`|\\theta_0| \\le u_{max} -
   u_{min}` (a fixed :math:`\\sigma`-modification is available, off by default);
5. :math:`u_k` is clipped to :math:`[u_{min}, u_{max}]`.

A measurement that is not finite or not plausible (``limits``), or a
reference that is not finite, makes ``step`` hold the last voltage without adapting
(telemetry ``fallback = 1``); the reference is clipped to the reachable range and the
reference model's load kept in it; ``step`` never raises.
"""

from __future__ import annotations

import math

import numpy as np

from ..checks import (
    DEFAULT_VALVE_RANGE,
    SignalLimits,
    check_positive,
    check_valve_limits,
    check_vector,
)
from ..errors import SettingsError
from ..loop import Measurement
from ..lti import StateSpace
from ._common import DEFAULT_M0, DEFAULT_SIGMA_S, SampledMRAC, check_bound
from .reference import ReferenceModel, reference_model

__all__ = [
    "DEFAULT_GAMMA",
    "MRAC",
]


#: Default adaptation rates (gamma_1, gamma_2, gamma_0) for signals in t and V.
DEFAULT_GAMMA: tuple[float, float, float] = (0.05, 0.01, 0.2)


class MRAC(SampledMRAC):
    """Lyapunov MRAC of Section II.B as a sampled output-feedback controller.

    Parameters
    ----------
    reference
        Reference model (default Table II: ``reference_model(t_s=20, rho=1)``).
    dt
        Sampling time (s).
    gamma_1, gamma_2
        Adaptation rates of Eq. 18-19 (``gamma_i/b`` of Eq. 20-21), in V/(t^3 s).
    gamma_0
        Rate of the adaptive bias (V/(t s)); 0 disables it.
    theta_init
        Initial ``(theta_1, theta_2)`` in V/t (default 0: nothing known).
    theta_max
        Half-width of the projection box of ``theta_1, theta_2`` (V/t).  The static
        inverse gain of the plant is about 3 V/t; the default 10 V/t is a generous bound.
    sigma_s, M0
        Switching sigma-modification (Ioannou & Sun 1996, Sec. 8.5.3): a
        parameter that moves more than ``M0 = (M0_1, M0_2)`` (V/t; the bias: 40 % of its
        box) from its initial value leaks back at up to ``sigma_s`` (1/s); inside ``M0``
        the law is the ideal one.  ``sigma_s = 0`` disables it.  Defaults
        :data:`~pavedesign.mrac.DEFAULT_SIGMA_S`, :data:`~pavedesign.mrac.DEFAULT_M0`;
        see docs/mrac.md for the choice.
    sigma
        Leakage of the fixed sigma-modification (1/s); 0 (default) disables it.
    u_min, u_max
        Valve limits (V).
    limits
        Plausible load range and reachable references
        (:meth:`pavedesign.plant.Plant.signal_limits`): an implausible load is a bad
        sample (held, nothing adapted), the reference is clipped to the reachable range
        before it reaches the reference model.  ``None``: only non-finite samples are
        bad, references are not limited.
    name
        Controller name in results.

    Raises
    ------
    SettingsError
        For a non-positive ``dt``, negative rates, limits out of order or initial
        parameters outside the projection box.
    """

    feedback = "output"

    def __init__(
        self,
        reference: ReferenceModel | None = None,
        *,
        dt: float = 0.1,
        gamma_1: float = DEFAULT_GAMMA[0],
        gamma_2: float = DEFAULT_GAMMA[1],
        gamma_0: float = DEFAULT_GAMMA[2],
        theta_init: tuple[float, float] = (0.0, 0.0),
        theta_max: float = 10.0,
        sigma: float = 0.0,
        sigma_s: float = DEFAULT_SIGMA_S,
        M0: tuple[float, float] = DEFAULT_M0,
        u_min: float = DEFAULT_VALVE_RANGE[0],
        u_max: float = DEFAULT_VALVE_RANGE[1],
        limits: SignalLimits | None = None,
        name: str = "mrac",
    ) -> None:
        self.reference = reference_model() if reference is None else reference
        self.dt = check_positive("dt", dt)
        self.Gamma = np.array(
            [
                check_positive("gamma_1", gamma_1, allow_zero=True),
                check_positive("gamma_2", gamma_2, allow_zero=True),
                check_positive("gamma_0", gamma_0, allow_zero=True),
            ]
        )
        self.sigma = check_positive("sigma", sigma, allow_zero=True)
        self.sigma_s = check_positive("sigma_s", sigma_s, allow_zero=True)
        m0 = check_vector("M0", M0, 2)
        self.M0 = (check_positive("M0[0]", float(m0[0])), check_positive("M0[1]", float(m0[1])))
        self.u_min, self.u_max = check_valve_limits(u_min, u_max)
        init = check_vector("theta_init", theta_init, 2)
        self.theta_max = check_bound(theta_max, init)
        self.theta_init = np.array([init[0], init[1], 0.0])
        self.bound = np.array([self.theta_max, self.theta_max, self.u_max - self.u_min])
        if max(self.M0) >= self.theta_max:
            raise SettingsError(
                f"M0 = {self.M0!r} must lie below theta_max = {self.theta_max!r}: the leakage "
                "must start inside the projection box (e.g. M0 = (4.0, 0.5) V/t)"
            )
        #: where the switching sigma starts, per parameter (the bias: 40 % of its box)
        self.m0 = np.array([self.M0[0], self.M0[1], 0.4 * self.bound[2]])
        self._finish_init(limits, name)

    # ------------------------------------------------------------------ protocol
    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        """Start a run at the operating point ``(u0, measurement.y)``.

        The reference model starts at rest at the measured load, the parameters at
        ``theta_init``, so the first command equals ``u0`` when ``r = y``.  Without a
        measurement the first finite ``y`` given to :meth:`step` is the operating point.
        """
        self._start(measurement, u0)
        self.theta = self.theta_init.copy()
        self._tele = self._telemetry(0.0, 0.0, 0.0, 0.0)

    def step(self, y: float, r: float) -> float:
        """One sample: measured load ``y`` and reference ``r`` (t) in, voltage out (V)."""
        r = self.guard.reference(r)
        y = self.guard.measurement(y)
        if not math.isfinite(r):
            r = self._r_prev if self._r_prev is not None else y
            bad_r = True
        else:
            bad_r = False
        if self.y0 is None and math.isfinite(y):
            self.y0 = y
        if self._r_prev is not None:  # 1. reference model over [t_{k-1}, t_k]
            self._advance_reference()
        if not math.isfinite(y) or not math.isfinite(r) or self.y0 is None or bad_r:
            return self._hold(r)
        rt, yt = r - self.y0, y - self.y0
        e = yt - self.x_m[0]
        phi = np.array([rt, -yt, 1.0])
        g = -self.Gamma * phi * e
        # 2.-5. trapezoidal rule over the sample (rectangle on the first sample of a run),
        # anti-windup judged on the law with theta_{k-1}, projection, the law with theta_k
        # clipped to the valve range.
        self.theta, sat, frozen = self._adapt(self.theta, self.theta_init, g, phi, r)
        self._tele = self._telemetry(float(sat), float(frozen), 0.0, e)
        return self._u

    def law(self, theta: tuple[float, float] | None = None) -> StateSpace:
        """The control law of Eq. 9 with the parameters frozen, in measurement form.

        .. math::
            u = u_0 + \\theta_1 (r - y_0) - \\theta_2 (y - y_0) + \\theta_0

        is affine in ``(y, r)``; its linear part is a law without state, input
        ``w = [y; r; u_a]``, output ``u``: :math:`D_c = [-\\theta_2,\\ \\theta_1,\\ 0]`
        (the offsets :math:`u_0, y_0, \\theta_0` move the operating point only).  With
        :func:`pavedesign.lti.feedback` it gives the loop the MRAC would be if its
        adaptation stopped; :func:`pavedesign.analysis.loop` reads its margins.

        Parameters
        ----------
        theta
            ``(theta_1, theta_2)`` in V/t; default the controller's present parameters.

        Returns
        -------
        StateSpace
            No state, ``dt`` of the controller.
        """
        th = self.theta[:2] if theta is None else check_vector("theta", theta, 2)
        return StateSpace(
            np.zeros((0, 0)),
            np.zeros((0, 3)),
            np.zeros((0, 0)),
            np.zeros((1, 0)),
            np.array([[-float(th[1]), float(th[0]), 0.0]]),
            self.dt,
            (),
            ("y", "r", "u_applied"),
            (),
            ("u",),
        )

    def telemetry(self) -> dict[str, float]:
        """``y_m`` (t), ``theta_1``, ``theta_2`` (V/t), ``theta_0`` (V), ``e`` (t),
        ``saturated``, ``frozen`` (adaptation skipped by anti-windup), ``fallback``
        (measurement not finite: last voltage held) as floats."""
        return dict(self._tele, **self.guard.telemetry())

    def _telemetry(self, saturated: float, frozen: float, fallback: float, e: float) -> dict:
        y_m = (self.y0 if self.y0 is not None else math.nan) + self.x_m[0]
        return {
            "y_m": float(y_m) if math.isfinite(y_m) else 0.0,
            "theta_1": float(self.theta[0]),
            "theta_2": float(self.theta[1]),
            "theta_0": float(self.theta[2]),
            "e": float(e),
            "saturated": float(saturated),
            "frozen": float(frozen),
            "fallback": float(fallback),
        }
