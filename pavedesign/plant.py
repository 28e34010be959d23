"""The symbolic CasADi plant of the load-application system (paper Eq. 1-6).

:func:`load_model` reads a model file and returns a :class:`Plant`.  The plant's
right-hand side is built in CasADi from :data:`pavedesign.equations.EQUATIONS`,
with the parameters as CasADi symbols too, so Jacobians with respect to states,
input, disturbances and parameters are all available.  :meth:`Plant.linearize`
returns a numpy :class:`~pavedesign.lti.StateSpace` from the CasADi Jacobians, and
:meth:`Plant.integrator` a stiff CasADi integrator ``F(x, u, d) -> x_next``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import overload

import casadi as ca
import numpy as np

from .checks import SignalLimits
from .equations import (
    DISTURBANCE_NAMES,
    EQUATIONS,
    INPUT_NAMES,
    OUTPUTS,
    STANDARD_GRAVITY,
    STATE_NAMES,
)
from .errors import DesignError, SettingsError
from .lti import StateSpace
from .modelfile import PARAMETER_RULES, ModelSpec, read_model_file

__all__ = [
    "PARAMETER_NAMES",
    "Plant",
    "load_model",
]


PARAMETER_NAMES: tuple[str, ...] = tuple(PARAMETER_RULES)


class Plant:
    """The hydraulic plant: symbolic model, numeric parameters and derived models.

    Parameters
    ----------
    spec
        Validated model file content (:func:`pavedesign.modelfile.read_model_file`).

    Attributes
    ----------
    spec
        The model file content.
    x, u, d, theta
        CasADi ``SX`` symbols of the states (5), input (1), disturbances
        (``Q_B``, ``F_d``) and parameters (:data:`PARAMETER_NAMES`).
    f_param
        CasADi Function ``f(x, u, d, theta) -> dx/dt`` (Eq. 6).
    f
        CasADi Function ``f(x, u, d) -> dx/dt`` with the model's parameter values.
    """

    def __init__(self, spec: ModelSpec) -> None:
        self.spec = spec
        self.x = ca.SX.sym("x", len(STATE_NAMES))
        self.u = ca.SX.sym("u", len(INPUT_NAMES))
        self.d = ca.SX.sym("d", len(DISTURBANCE_NAMES))
        self.theta = ca.SX.sym("theta", len(PARAMETER_NAMES))
        ns = self._namespace(self.x, self.u, self.d, self.theta)
        rhs = ca.vertcat(*[sum(t.expr(ns) for t in eq.terms) for eq in EQUATIONS])
        self.f_param = ca.Function(
            "f_param",
            [self.x, self.u, self.d, self.theta],
            [rhs],
            ["x", "u", "d", "theta"],
            ["xdot"],
        )
        theta0 = ca.DM(self.parameter_vector)
        self.f = ca.Function(
            "f",
            [self.x, self.u, self.d],
            [self.f_param(self.x, self.u, self.d, theta0)],
            ["x", "u", "d"],
            ["xdot"],
        )
        self._jacobians = ca.Function(
            "plant_jacobians",
            [self.x, self.u, self.d, self.theta],
            [ca.jacobian(rhs, v) for v in (self.x, self.u, self.d, self.theta)],
        )
        self._output_jacobians = {
            name: ca.Function(
                f"dout_{name}", [self.x, self.theta], [ca.jacobian(o.expr(ns), self.x)]
            )
            for name, o in OUTPUTS.items()
        }

    # ----------------------------------------------------------------- basics
    @staticmethod
    def _namespace(x, u, d, theta) -> SimpleNamespace:
        ns = {name: theta[i] for i, name in enumerate(PARAMETER_NAMES)}
        ns.update({name: x[i] for i, name in enumerate(STATE_NAMES)})
        ns.update({name: u[i] for i, name in enumerate(INPUT_NAMES)})
        # The pump flow enters Eq. 6 as a disturbance input; its nominal value is a parameter.
        ns.update({name: d[i] for i, name in enumerate(DISTURBANCE_NAMES)})
        return SimpleNamespace(**ns)

    @property
    def params(self) -> dict[str, float]:
        """Parameter name -> SI value."""
        return dict(self.spec.params)

    @property
    def parameter_vector(self) -> np.ndarray:
        """Parameter values in the order of :data:`PARAMETER_NAMES`."""
        return np.array([self.spec.params[n] for n in PARAMETER_NAMES], dtype=float)

    @property
    def state_names(self) -> tuple[str, ...]:
        """State names, in order."""
        return STATE_NAMES

    @property
    def valve_range(self) -> tuple[float, float]:
        """``(v_min, v_max)`` of the valve voltage in V."""
        return self.spec.valve_range

    @property
    def nominal_disturbance(self) -> np.ndarray:
        """``[Q_B, F_d]`` at nominal operation: the pump's flow and no external force."""
        return np.array([self.spec.params["Q_B"], 0.0])

    def output_names(self) -> tuple[str, ...]:
        """Names accepted by :meth:`output` and :meth:`linearize`."""
        return tuple(OUTPUTS)

    def _check_output(self, output: str) -> None:
        if output not in OUTPUTS:
            raise DesignError(f"output = {output!r} is not known; choose one of {list(OUTPUTS)}")

    def output(self, output: str, x: np.ndarray) -> np.ndarray | float:
        """Evaluate an output (``"pressure"``, ``"force"``, ``"load_kN"``, ``"load_t"``).

        ``x`` may be one state vector (5,), giving a float, or a batch (T, 5), giving
        an array (T,).
        """
        self._check_output(output)
        x = np.asarray(x, dtype=float)
        C = self.linearize(output).C
        return x @ C[0] if x.ndim == 2 else float(C[0] @ x)

    # ----------------------------------------------------------------- derived models
    def linearize(
        self,
        output: str | Sequence[str] = "load_t",
        x0: np.ndarray | None = None,
        u0: np.ndarray | None = None,
        d0: np.ndarray | None = None,
    ) -> StateSpace:
        """Linear state space from the CasADi Jacobians of Eq. 6.

        Parameters
        ----------
        output
            Output used for ``C``: ``"pressure"`` (Pa), ``"force"`` (N per cylinder),
            ``"load_kN"`` or ``"load_t"`` (total load), ``"piston_stroke"`` or
            ``"spool_position"`` (m); or a sequence of them for a multi-output ``C``
            (one row each, in that order: the measured signals of an observer,
            :mod:`pavedesign.estimation`).
        x0, u0, d0
            Operating point (defaults: zero state, zero input, nominal disturbance).
            Eq. 6 is affine, so the matrices do not depend on it.

        Returns
        -------
        StateSpace
            ``A = df/dx``, ``B = df/du``, ``E = df/dd``, ``C = dy/dx``, ``D = 0``.
        """
        names = (output,) if isinstance(output, str) else tuple(output)
        if not names:
            raise DesignError(f"output = {output!r}: give at least one output name")
        for name in names:
            self._check_output(name)
        x0 = np.zeros(len(STATE_NAMES)) if x0 is None else np.asarray(x0, float)
        u0 = np.zeros(len(INPUT_NAMES)) if u0 is None else np.asarray(u0, float)
        d0 = self.nominal_disturbance if d0 is None else np.asarray(d0, float)
        theta0 = self.parameter_vector
        A, B, E, _ = (np.array(m) for m in self._jacobians(x0, u0, d0, theta0))
        C = np.vstack([np.array(self._output_jacobians[o](x0, theta0)) for o in names])
        return StateSpace(
            A,
            B,
            E,
            C,
            np.zeros((len(names), 1)),
            None,
            STATE_NAMES,
            INPUT_NAMES,
            DISTURBANCE_NAMES,
            names,
            tuple(OUTPUTS[o].unit for o in names),
        )

    def parameter_jacobian(
        self, x: np.ndarray, u: np.ndarray, d: np.ndarray | None = None
    ) -> np.ndarray:
        """Sensitivity ``d(dx/dt)/d(theta)`` at a point, shape (5, n_params)."""
        d = self.nominal_disturbance if d is None else d
        return np.array(self._jacobians(x, u, d, self.parameter_vector)[3])

    def integrator(
        self, dt: float, method: str = "cvodes", *, reltol: float = 1e-12, abstol: float = 1e-14
    ) -> ca.Function:
        """A stiff CasADi integrator of the continuous model over one sample.

        Parameters
        ----------
        dt
            Integration interval (s).
        method
            CasADi integrator plugin: ``"cvodes"`` (default) or ``"idas"``.
        reltol, abstol
            Tolerances of the SUNDIALS solver; the states are scaled internally so
            that ``abstol`` applies to states of order one.

        Returns
        -------
        casadi.Function
            ``F(x, u, d) -> x_next`` with input and disturbances held over ``dt``.
        """
        if method not in ("cvodes", "idas"):
            raise DesignError(f"method = {method!r}; use a stiff integrator: 'cvodes' or 'idas'")
        if not (dt > 0 and np.isfinite(dt)):
            raise DesignError(f"dt = {dt!r} must be a positive finite number of seconds")
        # Scale states (x ~ 1e-2 m, p ~ 1e7 Pa) so one absolute tolerance fits all.
        scale = self.state_scale()
        z = ca.SX.sym("z", len(STATE_NAMES))
        pu = ca.vertcat(self.u, self.d)
        xdot = self.f(z * scale, self.u, self.d) / scale
        opts = {"reltol": reltol, "abstol": abstol, "max_num_steps": 100000}
        integ = ca.integrator("plant_step", method, {"x": z, "p": pu, "ode": xdot}, 0.0, dt, opts)
        x = ca.MX.sym("x", len(STATE_NAMES))
        u = ca.MX.sym("u", len(INPUT_NAMES))
        d = ca.MX.sym("d", len(DISTURBANCE_NAMES))
        res = integ(x0=x / scale, p=ca.vertcat(u, d))
        return ca.Function("F", [x, u, d], [res["xf"] * scale], ["x", "u", "d"], ["x_next"])

    def state_scale(self) -> np.ndarray:
        """Typical magnitude of each state at full valve voltage (for scaling)."""
        xs = np.abs(self.steady_state(self.valve_range[1]))
        return np.where(xs > 0, xs, 1.0) + 0.0 * xs

    def steady_state(self, v: float, d: np.ndarray | None = None) -> np.ndarray:
        """Equilibrium state for a constant valve voltage ``v`` (V) and disturbance ``d``."""
        sys = self.linearize("pressure")
        d = self.nominal_disturbance if d is None else np.asarray(d, float)
        return -np.linalg.solve(sys.A, sys.B[:, 0] * v + sys.E @ d)

    @overload
    def static_load(self, v: float, output: str = "load_t") -> float: ...

    @overload
    def static_load(self, v: np.ndarray, output: str = "load_t") -> np.ndarray | float: ...

    def static_load(self, v: np.ndarray | float, output: str = "load_t") -> np.ndarray | float:
        """Static map valve voltage -> output (default total load in t) at nominal pump flow.

        A float for a scalar ``v`` (also a 0-d array), one value per entry of a 1-D ``v``.
        """
        v_arr = np.atleast_1d(np.asarray(v, dtype=float))
        xs = np.array([self.steady_state(vi) for vi in v_arr])
        y = np.asarray(self.output(output, xs))  # xs is 2-D: already an array
        return y if np.ndim(v) else float(y[0])

    def reachable_range(self, output: str = "load_t") -> tuple[float, float]:
        """The output the plant reaches at the valve limits: ``static_load(u_min)`` and
        ``static_load(u_max)`` (t for the load), sorted."""
        a, b = (float(self.static_load(v, output)) for v in self.valve_range)
        return (min(a, b), max(a, b))

    def signal_limits(self, output: str = "load_t") -> SignalLimits:
        """Plausible load range and reachable references of a loop on this plant (issue 20).

        The sensor range is ``[sensors.load]`` of the model file: an explicit range, or
        :meth:`reachable_range` widened by ``margin`` times its span on each side; the
        references are limited to :meth:`reachable_range`.

        Raises
        ------
        SettingsError
            For an output other than ``"load_t"`` (only the load sensor is described).
        """
        if output != "load_t":
            raise SettingsError(
                f"output = {output!r}: the model file describes the load sensor only; "
                "use output = 'load_t'"
            )
        lo, hi = self.reachable_range(output)
        sensor = self.spec.sensor_load
        if sensor.range is not None:
            y_lo, y_hi = (v / (1000.0 * STANDARD_GRAVITY) for v in sensor.range)
        else:
            pad = float(sensor.margin or 0.0) * (hi - lo)
            y_lo, y_hi = lo - pad, hi + pad
        t_n = 1000.0 * STANDARD_GRAVITY  # N per tonne-force
        rate = math.inf if sensor.rate_max is None else sensor.rate_max / t_n
        return SignalLimits(y_lo, y_hi, lo, hi, rate_max=rate)

    def voltage_for_load(self, load: float, output: str = "load_t") -> float:
        """Valve voltage whose static load equals ``load`` (inverse of :meth:`static_load`)."""
        y0 = self.static_load(0.0, output)
        y1 = self.static_load(1.0, output)
        return (load - y0) / (y1 - y0)


def load_model(name_or_path: str | Path = "apt_load_system", *, as_printed: bool = False) -> Plant:
    """Load a plant model from a model file.

    Parameters
    ----------
    name_or_path
        Name of a shipped model (``"apt_load_system"``, the paper's Table I) or the
        path of a TOML model file.
    as_printed
        Use the values and units exactly as the paper prints them, converted to SI
        (this reproduces the paper's inconsistencies; see the model file's
        ``[corrections]``).

    Returns
    -------
    Plant
        The symbolic plant of Eq. 1-6.

    Raises
    ------
    pavedesign.errors.ModelFileError
        When the file is missing or invalid; the message names the file and field.
    """
    return Plant(read_model_file(name_or_path, as_printed=as_printed))
