"""The small protocol through which simulation knows a controller.

Every controller of pavedesign has ``dt`` (its sampling time in s), ``reset()`` and
``step(...) -> u``, plus a ``feedback`` attribute that says what it measures:

- ``feedback = "state"``: ``step(x_m, y, r)`` with the measured plant state ``x_m``
  (full-state feedback, the paper's MPC loop of Fig. 4) and output ``y``;
- ``feedback = "output"``: ``step(y, r)`` (the MRAC and PID loops of Fig. 4).

A controller may also offer ``telemetry() -> dict[str, float]`` (for instance the
MRAC's reference-model output and parameters, or the QP status of the constrained
DMPC); the simulator records whatever it returns after each step.

:func:`as_loop_controller` turns any of them into the one loop protocol
``reset()`` / ``step(measurement, r) -> u`` used by :mod:`pavedesign.simulate`.
Inside a loop nothing raises: controllers handle bad measurements themselves and
report it through their telemetry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .errors import SettingsError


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
    """

    t: float
    x: np.ndarray
    y: float


@runtime_checkable
class LoopController(Protocol):
    """The protocol the simulator uses: ``reset()`` and ``step(measurement, r) -> u``."""

    dt: float

    def reset(self) -> None:
        """Return to the initial run-time state."""

    def step(self, measurement: Measurement, r: float) -> float:
        """One sample: measurement and reference in, valve voltage out."""


class _Adapter:
    """Wraps a state- or output-feedback controller into :class:`LoopController`."""

    def __init__(self, controller: Any) -> None:
        self.controller = controller
        self.dt = float(controller.dt)
        self.name = getattr(controller, "name", type(controller).__name__)
        self._state = controller.feedback == "state"

    def reset(self) -> None:
        self.controller.reset()

    def step(self, measurement: Measurement, r: float) -> float:
        if self._state:
            return float(self.controller.step(measurement.x, measurement.y, r))
        return float(self.controller.step(measurement.y, r))

    def telemetry(self) -> dict[str, float]:
        tele = getattr(self.controller, "telemetry", None)
        return dict(tele()) if tele is not None else {}


def as_loop_controller(controller: Any) -> Any:
    """Return an object with ``dt``, ``reset()``, ``step(measurement, r)`` and ``telemetry()``.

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
            raise SettingsError(f"controller {controller!r} lacks '{attr}'; see pavedesign.control")
    return _Adapter(controller)
