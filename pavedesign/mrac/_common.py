"""Shared run-time helpers of the MRAC controllers: projection, anti-windup, the sample.

The argument checks are those of :mod:`pavedesign.checks`."""

from __future__ import annotations

import math

import numpy as np

from ..checks import check_positive
from ..errors import SettingsError
from ..loop import Measurement

__all__ = [
    "adaptation_step",
    "anti_windup_update",
    "check_bound",
    "clip_output",
    "keep_in_range",
    "start_point",
    "trapezoid_update",
]


def check_bound(theta_max: float, theta_init: np.ndarray, name: str = "theta_max") -> float:
    """Half-width of the projection box; ``theta_init`` must lie inside it."""
    bound = check_positive(name, theta_max)
    if np.any(np.abs(theta_init) > bound):
        raise SettingsError(
            f"initial parameters {theta_init.tolist()} lie outside the projection box "
            f"|theta| <= {name} = {bound}; enlarge {name} or move the initial values"
        )
    return bound


def anti_windup_update(
    theta: np.ndarray,
    delta: np.ndarray,
    phi: np.ndarray,
    u_unclipped: float,
    u_min: float,
    u_max: float,
    bound: float | np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Apply a parameter update with conditional integration and box projection.

    The update ``delta`` is skipped when the voltage the law asks for,
    ``u_unclipped``, lies beyond a valve limit and the update would push it further
    out (``delta . phi`` of the same sign); otherwise it is applied and the result
    projected onto the box ``|theta_i| <= bound_i``.

    Returns
    -------
    (theta_new, frozen)
    """
    push = float(delta @ phi)
    frozen = (u_unclipped > u_max and push > 0.0) or (u_unclipped < u_min and push < 0.0)
    if frozen or not np.all(np.isfinite(delta)):
        return theta, True
    return np.clip(theta + delta, -bound, bound), False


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
    reachable range ``[r_lo, r_hi]`` (issue 20: the model's state never leaves it).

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
) -> tuple[np.ndarray, float, bool, bool]:
    """One sample of a Lyapunov MRAC with regressor ``phi`` and adaptation rate ``g``.

    The order both MRACs of this package share: the trapezoidal increment
    (:func:`trapezoid_update`), conditional integration judged on the law with
    :math:`\\theta_{k-1}` and projection (:func:`anti_windup_update`), then the law
    :math:`u = u_0 + \\theta_k^T \\phi` clipped to the valve range (:func:`clip_output`).

    Returns
    -------
    (theta_new, u, saturated, frozen)
    """
    delta = trapezoid_update(g_prev, g, first_sample, dt, sigma, theta, theta_init)
    u_before = u0 + float(theta @ phi)
    theta, frozen = anti_windup_update(theta, delta, phi, u_before, u_min, u_max, bound)
    u, saturated = clip_output(u0 + float(theta @ phi), u_hold, u_min, u_max)
    return theta, u, saturated, frozen
