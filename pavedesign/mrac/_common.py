"""Shared run-time helpers of the MRAC controllers: limits, projection, checks."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import SettingsError


def check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    """``value`` as a float; raise :class:`SettingsError` unless finite and > 0 (or >= 0)."""
    ok = isinstance(value, int | float) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        need = "a finite number >= 0" if allow_zero else "a positive finite number"
        raise SettingsError(f"{name} = {value!r} must be {need}")
    return float(value)


def check_limits(u_min: float, u_max: float) -> tuple[float, float]:
    """Valve limits as floats; raise unless finite with ``u_min < u_max``."""
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in (u_min, u_max)):
        raise SettingsError(f"u_min = {u_min!r}, u_max = {u_max!r} must be finite volts")
    if not u_min < u_max:
        raise SettingsError(f"u_min = {u_min!r} V must be below u_max = {u_max!r} V")
    return float(u_min), float(u_max)


def check_vector(name: str, value: Sequence[float], n: int) -> np.ndarray:
    """A finite float vector of length ``n``; raise naming the field otherwise."""
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise SettingsError(f"{name} = {value!r} must be {n} finite numbers")
    return arr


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
