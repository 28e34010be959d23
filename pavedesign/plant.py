"""The symbolic CasADi plant of the load-application system (paper Eq. 1-6).

:func:`load_model` reads a model file and returns a :class:`Plant`.  The plant's
right-hand side is built in CasADi from the term tables of its structure
(:data:`pavedesign.equations.STRUCTURES`: the paper's linear Eq. 6, or the physical
nonlinear plant), with the parameters as CasADi symbols too, so Jacobians with respect
to states, input, disturbances and parameters are all available.  :meth:`Plant.linearize`
returns a numpy :class:`~pavedesign.lti.StateSpace` from the CasADi Jacobians (about a
steady state for a nonlinear plant), and :meth:`Plant.integrator` a stiff CasADi
integrator ``F(x, u, d) -> x_next``.  Steady states solve the plant's own equations:
a linear solve for an affine plant, CasADi's Newton ``rootfinder`` otherwise.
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
    INPUT_NAMES,
    OUTPUTS,
    RANGE_OF_STATE,
    STANDARD_GRAVITY,
    STATE_NAMES,
    STRUCTURES,
)
from .errors import DesignError, SettingsError
from .lti import StateSpace
from .modelfile import PARAMETER_RULES, STRUCTURE_RULES, ModelSpec, read_model_file

__all__ = [
    "PARAMETER_NAMES",
    "Plant",
    "load_model",
]


PARAMETER_NAMES: tuple[str, ...] = tuple(PARAMETER_RULES)

#: Time the plant is integrated from rest before Newton's method polishes a steady
#: state of a nonlinear plant (s): several times its slowest mode's time constant.
SETTLING_TIME = 10.0

#: Largest magnitude of an entry of a linear model's ``A``, ``B``, ``E`` (SI): far above any
#: hydraulic plant (Table I's largest is 5.6e11), and far enough below the ~1e37 at which
#: scipy's matrix exponential overflows that every sampling time up to 1e6 s discretises.
MAX_MATRIX_ENTRY = 1e30


class Plant:
    """The hydraulic plant: symbolic model, numeric parameters and derived models.

    Parameters
    ----------
    spec
        Validated model file content (:func:`pavedesign.modelfile.read_model_file`).
    operating_load_t
        Default operating point of :meth:`linearize` for a nonlinear plant: the steady
        state that gives this total load (t); ``None`` for the steady state at ``u0``
        (:meth:`at_load` sets it).

    Attributes
    ----------
    spec
        The model file content.
    x, u, d, theta
        CasADi ``SX`` symbols of the states (5), input (1), disturbances
        (``Q_B``, ``F_d``) and parameters (:attr:`parameter_names`).
    f_param
        CasADi Function ``f(x, u, d, theta) -> dx/dt`` (Eq. 6, or the physical plant's).
    f
        CasADi Function ``f(x, u, d) -> dx/dt`` with the model's parameter values.
    affine
        ``True`` when ``f`` is affine in ``(x, u, d)`` (the paper's Eq. 6): its
        Jacobians are then constant.
    """

    def __init__(self, spec: ModelSpec, operating_load_t: float | None = None) -> None:
        self.spec = spec
        self.operating_load_t = operating_load_t
        self.structure = STRUCTURES[spec.structure]
        self.parameter_names: tuple[str, ...] = tuple(spec.params)
        self.x = ca.SX.sym("x", len(STATE_NAMES))
        self.u = ca.SX.sym("u", len(INPUT_NAMES))
        self.d = ca.SX.sym("d", len(DISTURBANCE_NAMES))
        self.theta = ca.SX.sym("theta", len(self.parameter_names))
        ns = self._namespace(self.x, self.u, self.d, self.theta)
        rhs = ca.vertcat(*[sum(t.expr(ns) for t in eq.terms) for eq in self.structure.equations])
        xud = ca.vertcat(self.x, self.u, self.d)
        self.affine = not ca.depends_on(ca.jacobian(rhs, xud), xud)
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
        flows = ca.vertcat(*[o.expr(ns) for o in self.structure.flows.values()])
        self._flows = ca.Function("flows", [self.x, self.u, self.d, self.theta], [flows])
        self._solvers: dict[str, ca.Function] = {}
        self._steady_states: dict[tuple[float, ...], np.ndarray] = {}

    # ----------------------------------------------------------------- basics
    def _namespace(self, x, u, d, theta) -> SimpleNamespace:
        ns = {name: theta[i] for i, name in enumerate(self.parameter_names)}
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
        """Parameter values in the order of :attr:`parameter_names`."""
        return np.array([self.spec.params[n] for n in self.parameter_names], dtype=float)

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
        an array (T,).  Every output is linear in the states.
        """
        self._check_output(output)
        x = np.asarray(x, dtype=float)
        C = self._output_matrix((output,))
        return x @ C[0] if x.ndim == 2 else float(C[0] @ x)

    def _output_matrix(self, names: tuple[str, ...]) -> np.ndarray:
        """``C = dy/dx`` of the named outputs (constant: the outputs are linear)."""
        x0, theta0 = np.zeros(len(STATE_NAMES)), self.parameter_vector
        return np.vstack([np.array(self._output_jacobians[o](x0, theta0)) for o in names])

    def flow_terms(
        self, x: np.ndarray, u: float = 0.0, d: np.ndarray | None = None
    ) -> dict[str, float]:
        """The flow terms of the pressure equation at a state (m^3/s), by name.

        The structure's flows (:attr:`pavedesign.equations.Structure.flows`): pump,
        relief valve, leakage and the cylinders' term (Eq. 4-5).
        """
        d = self.nominal_disturbance if d is None else np.asarray(d, float)
        vals = np.array(self._flows(x, u, d, self.parameter_vector)).ravel()
        return dict(zip(self.structure.flows, (float(v) for v in vals), strict=True))

    def at_load(self, load_t: float) -> Plant:
        """This plant with :meth:`linearize`'s default operating point at ``load_t``.

        Every design that takes a plant (:func:`pavedesign.dmpc.design_for_plant`,
        :func:`pavedesign.estimation.design_kalman` ...) then works on the linearisation
        about the steady state that gives this total load (t).
        """
        return Plant(self.spec, operating_load_t=float(load_t))

    def operating_point(self, d: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """``(x0, u0)``: the state and voltage :meth:`linearize` linearises about by default.

        The steady state that gives ``operating_load_t`` (:meth:`at_load`) when it is set;
        otherwise ``u0 = 0`` and the zero state for an affine plant (its matrices do not
        depend on the point), the steady state at 0 V for a nonlinear one.
        """
        d = self.nominal_disturbance if d is None else np.asarray(d, float)
        if self.operating_load_t is not None:
            u0 = self.voltage_for_load(self.operating_load_t, d=d)
            return self.steady_state(u0, d), u0
        if self.affine:
            return np.zeros(len(STATE_NAMES)), 0.0
        return self.steady_state(0.0, d), 0.0

    # ----------------------------------------------------------------- derived models
    def linearize(
        self,
        output: str | Sequence[str] = "load_t",
        x0: np.ndarray | None = None,
        u0: np.ndarray | None = None,
        d0: np.ndarray | None = None,
        *,
        at_load_t: float | None = None,
    ) -> StateSpace:
        """Linear state space from the CasADi Jacobians of the plant's equations.

        Parameters
        ----------
        output
            Output used for ``C``: ``"pressure"`` (Pa), ``"force"`` (N per cylinder),
            ``"load_kN"`` or ``"load_t"`` (total load), ``"piston_stroke"`` or
            ``"spool_position"`` (m); or a sequence of them for a multi-output ``C``
            (one row each, in that order: the measured signals of an observer,
            :mod:`pavedesign.estimation`).
        x0, u0, d0
            Operating point (defaults: zero input, nominal disturbance, and the zero
            state for an affine plant, the steady state at ``u0`` otherwise).  Eq. 6 is
            affine, so its matrices do not depend on it.
        at_load_t
            Linearise about the steady state that gives this total load (t)
            (:meth:`voltage_for_load`, :meth:`steady_state`) instead of ``x0, u0``.
            Default: the plant's ``operating_load_t`` (:meth:`at_load`) when neither
            ``x0`` nor ``u0`` is given.

        Returns
        -------
        StateSpace
            ``A = df/dx``, ``B = df/du``, ``E = df/dd``, ``C = dy/dx``, ``D = 0``, in
            deviations from the operating point for a nonlinear plant.

        Raises
        ------
        DesignError
            For an unknown output, or ``at_load_t`` given together with ``x0`` or ``u0``.
        """
        names = (output,) if isinstance(output, str) else tuple(output)
        if not names:
            raise DesignError(f"output = {output!r}: give at least one output name")
        for name in names:
            self._check_output(name)
        d0 = self.nominal_disturbance if d0 is None else np.asarray(d0, float)
        if at_load_t is None and x0 is None and u0 is None:
            x0, u = self.operating_point(d0)
            u0 = np.array([u])
        if at_load_t is not None:
            if x0 is not None or u0 is not None:
                raise DesignError(
                    f"at_load_t = {at_load_t!r} sets the operating point: give it or x0/u0, "
                    "not both"
                )
            u0 = np.array([self.voltage_for_load(float(at_load_t), d=d0)])
            x0 = self.steady_state(u0[0], d0)
        u0 = np.zeros(len(INPUT_NAMES)) if u0 is None else np.atleast_1d(np.asarray(u0, float))
        if x0 is None:
            x0 = np.zeros(len(STATE_NAMES)) if self.affine else self.steady_state(u0[0], d0)
        x0 = np.asarray(x0, float)
        theta0 = self.parameter_vector
        A, B, E, _ = (np.array(m) for m in self._jacobians(x0, u0, d0, theta0))
        self._check_matrices({"A": A, "B": B, "E": E}, x0, u0, d0)
        return StateSpace(
            A,
            B,
            E,
            self._output_matrix(names),
            np.zeros((len(names), 1)),
            None,
            STATE_NAMES,
            INPUT_NAMES,
            DISTURBANCE_NAMES,
            names,
            tuple(OUTPUTS[o].unit for o in names),
        )

    def _check_matrices(
        self, mats: dict[str, np.ndarray], x0: np.ndarray, u0: np.ndarray, d0: np.ndarray
    ) -> None:
        """Raise a DesignError naming the parameter that makes an entry of the linear model
        non-finite or beyond :data:`MAX_MATRIX_ENTRY`: the one outside its plausible range
        (``[plausible]`` of the model file) whose return into it fixes the entry."""

        def usable(m: np.ndarray) -> bool:
            return bool(np.all(np.isfinite(m)) and np.max(np.abs(m)) <= MAX_MATRIX_ENTRY)

        bad = {k: m for k, m in mats.items() if not usable(m)}
        if not bad:
            return
        name, m = next(iter(bad.items()))
        i, j = np.unravel_index(
            np.argmax(~np.isfinite(m) | (np.abs(m) > MAX_MATRIX_ENTRY)), m.shape
        )
        theta = self.parameter_vector
        ranges = self.spec.plausible
        outside = [k for k, p in enumerate(self.parameter_names)
                   if p in ranges and not ranges[p][0] <= theta[k] <= ranges[p][1]]  # fmt: skip
        fixing = []
        for k in outside:
            trial = theta.copy()
            trial[k] = np.clip(theta[k], *ranges[self.parameter_names[k]])
            if all(usable(np.array(x)) for x in self._jacobians(x0, u0, d0, trial)[:3]):
                fixing.append(k)
        rules = STRUCTURE_RULES[self.spec.structure]

        def described(k: int) -> str:
            p = self.parameter_names[k]
            (lo, hi), unit = ranges[p], rules[p].si_unit
            return f"{p} = {theta[k]:g} {unit} (plausible {lo:g} to {hi:g} {unit})"

        culprits = ", ".join(described(k) for k in (fixing or outside))
        cause = (
            f"it comes from {culprits}: bring it into its plausible range"
            if culprits
            else "every parameter is within its plausible range: check the operating point"
        )
        raise DesignError(
            f"model {self.spec.name!r}: the linear model's {name}[{i}, {j}] = {m[i, j]:g} is "
            f"not finite or beyond {MAX_MATRIX_ENTRY:g}, so no run can use it; {cause}"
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
        """Typical magnitude of each state (for scaling): at full valve voltage for an
        affine plant, the bounds of the model file's ``[ranges]`` for a nonlinear one."""
        if not self.affine:
            return self._range_scale()
        xs = np.abs(self.steady_state(self.valve_range[1]))
        return np.where(xs > 0, xs, 1.0) + 0.0 * xs

    def steady_state(self, v: float, d: np.ndarray | None = None) -> np.ndarray:
        """Equilibrium state for a constant valve voltage ``v`` (V) and disturbance ``d``.

        Solves ``f(x, v, d) = 0``, the plant's own equations: one linear solve for an
        affine plant (Eq. 6); for a nonlinear one the plant is integrated from rest for
        :data:`SETTLING_TIME` and CasADi's Newton ``rootfinder`` polishes the result
        (states scaled by the model file's ``[ranges]``).

        Raises
        ------
        DesignError
            When Newton's method does not converge.
        """
        d = self.nominal_disturbance if d is None else np.asarray(d, float)
        if self.affine:
            sys = self.linearize("pressure")
            return -np.linalg.solve(sys.A, sys.B[:, 0] * v + sys.E @ d)
        pu = np.concatenate([[float(v)], d])
        key = tuple(pu.tolist())
        if key not in self._steady_states:
            z0 = self._solve("settle", np.zeros(len(STATE_NAMES)), pu, f"steady_state({v!r})")
            z = self._solve("steady", z0, pu, f"steady_state(v = {v!r})")
            self._steady_states[key] = z * self._range_scale()
        return self._steady_states[key].copy()

    def _range_scale(self) -> np.ndarray:
        """Scale of each state for the solvers: the largest bound of its ``[ranges]``."""
        bounds = [self.spec.ranges.get(RANGE_OF_STATE[n], (0.0, 1.0)) for n in STATE_NAMES]
        return np.array([max(abs(lo), abs(hi)) or 1.0 for lo, hi in bounds])

    def _solver(self, name: str) -> ca.Function:
        """The cached CasADi solvers of a nonlinear plant's steady states (scaled states
        ``z = x / scale``): ``"settle"`` integrates from rest, ``"steady"`` solves
        ``f = 0`` for ``z``, ``"load"`` solves ``f = 0, y(x) = load`` for ``(z, v)``."""
        if name not in self._solvers:
            scale, n = self._range_scale(), len(STATE_NAMES)
            z, v = ca.SX.sym("z", n), ca.SX.sym("v")
            d, y_ref = ca.SX.sym("d", len(DISTURBANCE_NAMES)), ca.SX.sym("y_ref", 2)
            g = self.f(z * scale, v, d) / scale
            opts = {"abstol": 1e-12, "max_iter": 60, "error_on_fail": True}
            if name == "settle":
                ode = {"x": z, "p": ca.vertcat(v, d), "ode": g}
                iopts = {"reltol": 1e-6, "abstol": 1e-8, "max_num_steps": 100000}
                fn = ca.integrator("settle", "cvodes", ode, 0.0, SETTLING_TIME, iopts)
            elif name == "steady":
                fn = ca.rootfinder("steady", "newton", ca.Function(
                    "g", [z, ca.vertcat(v, d)], [g]), opts)  # fmt: skip
            else:  # y_ref = (load, its scale); c: the output's row of C
                c = ca.SX.sym("c", n)
                w = ca.vertcat(z, v)
                res = ca.vertcat(g, (ca.dot(c, z * scale) - y_ref[0]) / y_ref[1])
                fn = ca.rootfinder("load", "newton", ca.Function(
                    "g", [w, ca.vertcat(d, y_ref, c)], [res]), opts)  # fmt: skip
            self._solvers[name] = fn
        return self._solvers[name]

    def _solve(self, name: str, guess: np.ndarray, p: np.ndarray, what: str) -> np.ndarray:
        """Call a solver of :meth:`_solver`; a failure is a :class:`DesignError`."""
        solver = self._solver(name)
        try:
            out = solver(x0=guess, p=p)["xf"] if name == "settle" else solver(guess, p)
            return np.array(out).ravel()
        except RuntimeError as e:
            raise DesignError(
                f"{what}: no steady state found by {name!r} on the plant's equations ({e}); "
                "is the plant stable at this input? check the model file's parameters"
            ) from e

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
        """Plausible load range and reachable references of a loop on this plant.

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

    def voltage_for_load(
        self, load: float, output: str = "load_t", *, d: np.ndarray | None = None
    ) -> float:
        """Valve voltage whose static output equals ``load`` (inverse of :meth:`static_load`).

        Exact for an affine plant; for a nonlinear one Newton's method solves
        ``f(x, v, d) = 0, y(x) = load`` for ``(x, v)`` from the steady state at the
        voltage interpolated between the valve's limits.
        """
        self._check_output(output)
        if self.affine and d is None:
            y0, y1 = self.static_load(0.0, output), self.static_load(1.0, output)
            return (load - y0) / (y1 - y0)
        d = self.nominal_disturbance if d is None else np.asarray(d, float)
        if self.affine:
            y0, y1 = (float(self.output(output, self.steady_state(v, d))) for v in (0.0, 1.0))
            return (load - y0) / (y1 - y0)
        lo, hi = self.valve_range
        y_lo, y_hi = (float(self.output(output, self.steady_state(v, d))) for v in (lo, hi))
        v_guess = lo + (load - y_lo) / (y_hi - y_lo) * (hi - lo)
        scale = self._range_scale()
        guess = np.concatenate([self.steady_state(v_guess, d) / scale, [v_guess]])
        c = self._output_matrix((output,))[0]
        p = np.concatenate([d, [load, max(abs(load), 1e-12)], c])
        return float(self._solve("load", guess, p, f"voltage_for_load({load!r})")[-1])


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
