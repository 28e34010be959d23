"""The small protocol through which simulation knows a controller.

Every controller of pavedesign has ``dt`` (its sampling time in s),
``reset(measurement=None, u0=0.0)`` and ``step(...) -> u``, plus a ``feedback``
attribute that says what it measures:

- ``feedback = "state"``: ``step(x_m, y, r)`` with the measured plant state ``x_m``
  (full-state feedback, the paper's MPC loop of Fig. 4) and output ``y``;
- ``feedback = "output"``: ``step(y, r)`` (the MRAC and PID loops of Fig. 4, and the
  observer-based DMPC, whose ``measured`` names the signals it reads: it gets
  :attr:`Measurement.signals`).

A controller may also offer ``telemetry() -> dict[str, float]`` (for instance the
MRAC's reference-model output and parameters, or the QP status of the constrained
DMPC); the simulator records whatever it returns after each step.

:func:`as_loop_controller` turns any of them into the one loop protocol
``reset(measurement, u0)`` / ``step(measurement, r) -> u`` used by
:mod:`pavedesign.sim`.  ``reset`` receives the measurement at the start of a run
and the valve voltage the plant was held at, so that a controller starts bumpless
(the DMPC takes ``x_m(k-1)`` and ``u(k-1)`` from them, the MRAC its reference-model
state, the PID its integrator).
Inside a loop nothing raises: controllers handle bad measurements themselves and
report it through their telemetry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import SettingsError

__all__ = [
    "LoopController",
    "Measurement",
    "as_loop_controller",
    "with_faults",
]


@dataclass(frozen=True)
class Measurement:
    """What a controller may measure at a sampling instant.

    Attributes
    ----------
    t
        Time (s).
    x
        Measured plant state (5,), in SI (the states of Eq. 6).
    y
        Measured controlled output (total load in tonne-force by default).
    signals
        The signals an output-feedback controller with ``measured`` reads, in that
        order (with their sensor noise), or ``None``.
    """

    t: float
    x: np.ndarray
    y: float
    signals: np.ndarray | None = None


@runtime_checkable
class LoopController(Protocol):
    """The protocol the simulator uses: ``reset(measurement, u0)``, ``step(measurement, r)``."""

    dt: float

    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        """Return to the initial run-time state, starting from ``measurement`` at ``u0``."""

    def step(self, measurement: Measurement, r: float) -> float:
        """One sample: measurement and reference in, valve voltage out."""


class _Adapter:
    """Wraps a state- or output-feedback controller into :class:`LoopController`."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.dt = float(controller.dt)
        self.name = getattr(controller, "name", type(controller).__name__)
        self._state = controller.feedback == "state"
        self.measured = getattr(controller, "measured", None)

    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        self.controller.reset(measurement, u0)

    def step(self, measurement: Measurement, r: float) -> float:
        if self._state:
            return float(self.controller.step(measurement.x, measurement.y, r))
        if self.measured and measurement.signals is not None:
            return float(self.controller.step(measurement.signals, r))
        return float(self.controller.step(measurement.y, r))

    def telemetry(self) -> dict[str, float]:
        tele = getattr(self.controller, "telemetry", None)
        return dict(tele()) if tele is not None else {}


def as_loop_controller(controller: Any) -> Any:
    """Return an object with ``dt``, ``reset``, ``step(measurement, r)`` and ``telemetry()``.

    Parameters
    ----------
    controller
        Any pavedesign controller: it has ``dt``, ``reset()``, ``step`` and
        ``feedback`` in ``{"state", "output"}``.

    Raises
    ------
    SettingsError
        When the object does not follow the protocol.
    """
    feedback = getattr(controller, "feedback", None)
    if feedback not in ("state", "output"):
        raise SettingsError(
            f"controller {controller!r} has feedback = {feedback!r}; a pavedesign controller "
            "declares feedback = 'state' (step(x_m, y, r)) or 'output' (step(y, r))"
        )
    for attr in ("dt", "reset", "step"):
        if not hasattr(controller, attr):
            raise SettingsError(f"controller {controller!r} lacks '{attr}'; see pavedesign.loop")
    return _Adapter(controller)


class _Faulty:
    """A controller whose measured output or reference is replaced at given samples."""

    def __init__(self, controller: Any, y: dict[int, float], r: dict[int, float]) -> None:
        self.controller = controller
        self.dt = float(controller.dt)
        self.feedback = controller.feedback
        self.measured = getattr(controller, "measured", None)
        self.name = getattr(controller, "name", type(controller).__name__)
        self._y, self._r = dict(y), dict(r)
        self._k = 0

    def reset(self, measurement: Measurement | None = None, u0: float = 0.0) -> None:
        self._k = 0
        self.controller.reset(measurement, u0)

    def step(self, *args: Any) -> Any:
        values = list(args)
        k, self._k = self._k, self._k + 1
        if k in self._y:
            values[-2] = self._y[k]
        if k in self._r:
            values[-1] = self._r[k]
        return self.controller.step(*values)

    def telemetry(self) -> dict[str, float]:
        tele = getattr(self.controller, "telemetry", None)
        return dict(tele()) if tele is not None else {}


def with_faults(
    controller: Any,
    *,
    y: dict[int, float] | None = None,
    r: dict[int, float] | None = None,
) -> Any:
    """``controller`` with the measured output or the reference replaced at some samples.

    The fault injection of ``docs/simulation.md`` (a 20 t spike, ``y = 1e308``,
    ``r = 1e308`` for one sample): sample ``k`` is the ``k``-th call of ``step`` after
    ``reset`` (0 at ``t = 0``).  Only the value the controller sees changes; the plant is untouched.

    Parameters
    ----------
    controller
        A pavedesign controller (see :func:`as_loop_controller`).
    y, r
        Sample index -> the measured output (t) or the reference (t) given instead.

    Raises
    ------
    SettingsError
        When the controller does not follow the protocol or an index is negative.
    """
    as_loop_controller(controller)  # the protocol check
    for name, faults in (("y", y or {}), ("r", r or {})):
        if any(not isinstance(k, int) or k < 0 for k in faults):
            raise SettingsError(f"{name} faults {faults!r}: sample indices must be ints >= 0")
    return _Faulty(controller, y or {}, r or {})
