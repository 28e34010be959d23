"""Shared run-time helpers of the MRAC controllers: anti-windup, leakage, projection.

The argument checks are those of :mod:`pavedesign.checks`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..checks import MeasurementGuard, SignalLimits, check_positive
from ..errors import SettingsError
from ..loop import Measurement

__all__ = [
    "DEFAULT_M0",
    "DEFAULT_SIGMA_S",
    "DEFAULT_SS_M0",
    "SampledMRAC",
    "adaptation_step",
    "check_bound",
    "clip_output",
    "keep_in_range",
    "start_point",
    "switching_sigma",
    "trapezoid_update",
]


#: Largest leakage rate of the switching sigma-modification (1/s): a parameter far
#: outside ``M0`` returns with a time constant of 3.3 s, well below the reference
#: model's 25 s settling (measured: 0.1 1/s lets theta_2 reach 1.2 V/t in the
#: saturation scenario of the C tests, 0.3 1/s keeps it below 0.95 V/t).
DEFAULT_SIGMA_S: float = 0.3
#: Where the switching sigma starts, ``(theta_1, theta_2)`` in V/t (the bias theta_0
#: starts at 40 % of its box, 9.6 V for 0-24 V).  theta_1 (feedforward) 4 V/t: twice
#: its largest value on the paper's runs (2.1 V/t).  theta_2 (feedback) 0.5 V/t: the
#: paper's runs use |theta_2| <= 0.31 V/t, while a static load feedback above 0.08 V/t
#: already makes the sampled loop unstable (the 19.7 rad/s mode), which is how the
#: unmodified MRAC ends in a limit cycle between the valve limits.
DEFAULT_M0: tuple[float, float] = (4.0, 0.5)
#: Where the switching sigma starts for the state-space MRAC's gains (scaled to each box).
DEFAULT_SS_M0: float = 4.0


def check_bound(theta_max: float, theta_init: np.ndarray, name: str = "theta_max") -> float:
    """Half-width of the projection box; ``theta_init`` must lie inside it."""
    bound = check_positive(name, theta_max)
    if np.any(np.abs(theta_init) > bound):
        raise SettingsError(
            f"initial parameters {theta_init.tolist()} lie outside the projection box "
            f"|theta| <= {name} = {bound}; enlarge {name} or move the initial values"
        )
    return bound


def start_point(
    measurement: Measurement | None, u0: float, u_min: float, u_max: float
) -> tuple[float, float | None]:
    """Operating point ``(u_0, y_0)`` of a run for ``reset``.

    ``u0`` is clipped to the valve range (``u_min`` when not finite); ``y_0`` is the
    measured load, or ``None`` when there is no finite measurement (then the first
    finite ``y`` given to ``step`` is used).
    """
    u0 = float(u0) if math.isfinite(float(u0)) else u_min
    y = None if measurement is None else float(measurement.y)
    return min(max(u0, u_min), u_max), (y if y is not None and math.isfinite(y) else None)


def trapezoid_update(
    g_prev: np.ndarray | None,
    g: np.ndarray,
    first_sample: bool,
    dt: float,
    sigma: float,
    theta: np.ndarray,
    theta_init: np.ndarray,
) -> np.ndarray:
    """Parameter increment over one sample: trapezoidal rule plus sigma-leakage.

    .. math::
        \\Delta\\theta_k = \\tfrac{\\Delta t}{2}(g_{k-1} + g_k)
        - \\Delta t\\,\\sigma(\\theta_{k-1} - \\theta(0)),

    with the rectangle :math:`\\Delta t\\, g_k` when the previous rate is unknown
    (``g_prev`` is ``None``, after a fallback) and no integration on the
    ``first_sample`` of a run.
    """
    if g_prev is None:
        delta = np.zeros_like(g) if first_sample else dt * g
    else:
        delta = 0.5 * dt * (g_prev + g)
    return delta - dt * sigma * (theta - theta_init)


def keep_in_range(x_m0: float, r_lo: float, r_hi: float, y0: float | None) -> float:
    """The reference model's deviation ``x_m0`` kept so that ``y0 + x_m0`` lies in the
    reachable range ``[r_lo, r_hi]`` (the model's state never leaves it).

    Fed references inside the range, the critically damped (or overdamped) model never
    leaves it on its own (its impulse response is non-negative); the clip acts only
    when a run starts at a load outside the reachable range."""
    y = (y0 or 0.0) + x_m0
    if y < r_lo:
        return r_lo - (y0 or 0.0)
    if y > r_hi:
        return r_hi - (y0 or 0.0)
    return x_m0


def clip_output(u: float, u_hold: float, u_min: float, u_max: float) -> tuple[float, bool]:
    """The law's voltage clipped to ``[u_min, u_max]`` (``u_hold`` if not finite).

    Returns
    -------
    (u_clipped, saturated)
    """
    if not math.isfinite(u):  # cannot happen with a bounded theta; kept as a guard
        u = u_hold
    return min(max(u, u_min), u_max), bool(u > u_max or u < u_min)


def switching_sigma(
    dev: np.ndarray, m0: np.ndarray, two_m0: np.ndarray, sigma_s: float
) -> np.ndarray:
    """Leakage rate of the switching sigma-modification, per parameter (1/s).

    .. math::
        \\sigma_s(|\\tilde\\theta_i|) = \\begin{cases} 0 & |\\tilde\\theta_i| \\le M_{0,i} \\\\
        \\sigma_0 (|\\tilde\\theta_i| / M_{0,i} - 1)
            & M_{0,i} < |\\tilde\\theta_i| \\le 2 M_{0,i} \\\\
        \\sigma_0 & |\\tilde\\theta_i| > 2 M_{0,i} \\end{cases}

    with :math:`\\tilde\\theta = \\theta - \\theta(0)` (Ioannou & Sun, *Robust Adaptive
    Control*, 1996, Sec. 8.5.3, the continuous switching-sigma; here per parameter).
    Inside :math:`M_0` there is no leakage, so the ideal (unmodified) law and its
    convergence are kept; beyond it the leakage pulls the parameter back.
    """
    a = np.abs(dev)
    return np.where(a <= m0, 0.0, np.where(a <= two_m0, sigma_s * (a / m0 - 1.0), sigma_s))


def adaptation_step(
    theta: np.ndarray,
    g: np.ndarray,
    g_prev: np.ndarray | None,
    first_sample: bool,
    phi: np.ndarray,
    *,
    dt: float,
    sigma: float,
    theta_init: np.ndarray,
    bound: float | np.ndarray,
    u0: float,
    u_hold: float,
    u_min: float,
    u_max: float,
    sigma_s: float = 0.0,
    m0: np.ndarray | None = None,
) -> tuple[np.ndarray, float, bool, bool]:
    """One sample of a Lyapunov MRAC with regressor ``phi`` and adaptation rate ``g``.

    The order both MRACs of this package share (an MRAC that recovers):

    1. the gradient increment over the sample, :math:`\\Delta_g` (trapezoidal rule,
       :func:`trapezoid_update` without leakage);
    2. the leakage :math:`\\Delta t\\,(\\sigma + \\sigma_s(|\\tilde\\theta|))\\,\\tilde\\theta`
       (fixed ``sigma`` plus the switching sigma, :func:`switching_sigma`);
    3. **anti-windup for theta**: while the law with :math:`\\theta_{k-1}` lies beyond a
       valve limit (or the gradient is not finite) the gradient is dropped (``frozen``)
       and only the leakage acts, so a parameter at its bound comes back;
    4. projection onto the box ``|theta_i| <= bound_i``, then the law
       :math:`u = u_0 + \\theta_k^T \\phi` clipped to the valve range (:func:`clip_output`).

    Returns
    -------
    (theta_new, u, saturated, frozen)
    """
    grad = trapezoid_update(g_prev, g, first_sample, dt, 0.0, theta, theta_init)
    dev = theta - theta_init
    if m0 is None or sigma_s == 0.0:
        sig: float | np.ndarray = sigma
    else:
        sig = sigma + switching_sigma(dev, m0, 2.0 * m0, sigma_s)
    leak = dt * sig * dev
    u_before = u0 + float(theta @ phi)
    frozen = bool(u_before > u_max or u_before < u_min) or not bool(np.all(np.isfinite(grad)))
    step = -leak if frozen else grad - leak
    theta = np.clip(theta + step, -bound, bound)
    u, saturated = clip_output(u0 + float(theta @ phi), u_hold, u_min, u_max)
    return theta, u, saturated, frozen


class SampledMRAC:
    """The run time both MRACs share: reference model, fallback and adaptation step.

    A subclass sets ``reference``, ``dt``, ``Gamma``-like rates, ``sigma``,
    ``sigma_s``, ``u_min``, ``u_max``, ``bound`` and ``m0`` in its ``__init__``, then
    calls :meth:`_finish_init`; its ``reset`` calls :meth:`_start` before setting its
    parameters, and it defines ``_telemetry(saturated, frozen, fallback, e)``.
    """

    reference: Any
    dt: float
    sigma: float
    sigma_s: float
    u_min: float
    u_max: float
    bound: np.ndarray
    """Box of each adapted parameter (|theta_i| <= bound_i; the bias's box is the valve's
    range), the projection of the adaptation step; read by the generated C."""
    m0: np.ndarray
    """Switching-sigma radius of each parameter (leakage starts beyond m0, full at 2 m0)."""
    _tele: dict[str, float]

    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        raise NotImplementedError  # pragma: no cover

    def _telemetry(self, saturated: float, frozen: float, fallback: float, e: float) -> dict:
        raise NotImplementedError  # pragma: no cover

    def _finish_init(self, limits: SignalLimits | None, name: str) -> None:
        """Name, measurement guard, reachable references, the reference model's exact
        ZOH over one sample; then :meth:`reset`."""
        self.name = str(name)
        self.guard = MeasurementGuard(limits, self.dt)
        self._r_lo, self._r_hi = self.guard.reference_range()
        self.Ad, self.Bd = self.reference.discretize(self.dt)
        self.reset()

    def _start(self, measurement: Measurement | None, u0: float) -> None:
        """The start of ``reset``: operating point (an implausible load is no operating
        point), reference model at rest, no previous sample."""
        self.u0, self.y0 = start_point(measurement, u0, self.u_min, self.u_max)
        self.guard.reset(self.y0)
        if self.y0 is not None and not self.guard.plausible(self.y0):
            self.y0 = None
        self.x_m = np.zeros(2)
        self._g_prev: np.ndarray | None = None
        self._r_prev: float | None = None
        self._u = self.u0

    def _advance_reference(self) -> None:
        """Step 1: the reference model over :math:`[t_{k-1}, t_k]` with ``r_prev`` held,
        its load kept in the reachable range (:func:`keep_in_range`)."""
        assert self._r_prev is not None
        self.x_m = self.Ad @ self.x_m + self.Bd * (self._r_prev - (self.y0 or 0.0))
        self.x_m[0] = keep_in_range(self.x_m[0], self._r_lo, self._r_hi, self.y0)

    def _hold(self, r: float) -> float:
        """The fallback of a bad sample: the last voltage held, nothing adapted (the
        next sample integrates by the rectangle rule), a finite ``r`` remembered."""
        self._r_prev = r if math.isfinite(r) else self._r_prev
        self._g_prev = None
        self._tele = self._telemetry(self._tele["saturated"], 0.0, 1.0, self._tele["e"])
        return self._u

    def _adapt(
        self, theta: np.ndarray, theta_init: np.ndarray, g: np.ndarray, phi: np.ndarray, r: float
    ) -> tuple[np.ndarray, bool, bool]:
        """Steps 2-5 (:func:`adaptation_step`); sets the voltage and remembers ``g``, ``r``.

        Returns
        -------
        (theta_new, saturated, frozen)
        """
        theta, self._u, sat, frozen = adaptation_step(
            theta, g, self._g_prev, self._r_prev is None, phi, dt=self.dt, sigma=self.sigma,
            theta_init=theta_init, bound=self.bound, u0=self.u0, u_hold=self._u,
            u_min=self.u_min, u_max=self.u_max, sigma_s=self.sigma_s, m0=self.m0,
        )  # fmt: skip
        self._g_prev, self._r_prev = g, r
        return theta, sat, frozen
