"""Closed-loop simulation of a sampled controller on the plant (paper Fig. 4).

:func:`simulate` runs one :class:`~pavedesign.scenarios.Scenario` with one controller
that follows the protocol of :mod:`pavedesign.loop`.  At every sampling instant
``t_k = k dt`` (``dt`` is the controller's) the simulator

1. measures the plant (the output, and the state for state-feedback controllers),
   optionally with Gaussian noise on the load sensor;
2. asks the controller for the valve voltage ``u(k) = step(measurement, r(k))``;
3. applies it through the valve: clipped to the valve range, a non-finite command
   holds the previous voltage (the actuator never leaves [0, 24] V);
4. holds ``u(k)`` and the disturbance ``d(k)`` over the sample (zero-order hold) and
   advances the plant: an affine plant (the paper's Eq. 6) by its exact zero-order-hold
   model,

   .. math:: x(k+1) = A_d x(k) + B_d u(k) + E_d \\left(d_{nom} + \\Delta d(k)\\right),

   a nonlinear plant (:attr:`pavedesign.plant.Plant.affine` false, the physical plant)
   on its own equations, integrated continuously over the sample by one CasADi cvodes
   integrator built for the run (:meth:`pavedesign.plant.Plant.integrator`, relative
   tolerance :data:`NONLINEAR_RTOL`).  ``method`` chooses otherwise: ``"integrator"``
   integrates an affine plant too, ``"zoh"`` runs a nonlinear plant's linearisation
   about its operating point (:meth:`pavedesign.plant.Plant.operating_point`), in
   deviations from it, from that linear model's own equilibrium at ``r(0)``;
5. records the controller's telemetry (reference-model output, theta, QP status ...).

With ``substeps > 1`` the plant is also recorded between samples (``dt/substeps``),
which shows the lightly damped modes that a 0.1 s sampling aliases.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..checks import check_positive_int
from ..errors import SettingsError
from ..loop import Measurement, as_loop_controller
from ..lti import StateSpace
from ..plant import Plant
from ..scenarios import LoopStart, Scenario
from .result import SimResult, frozen

__all__ = ["NONLINEAR_RTOL", "simulate"]

#: Relative tolerance of the cvodes integrator of a nonlinear plant (the absolute one
#: is 1e-2 of it on states scaled by the model file's ``[ranges]``): the open-loop
#: benchmark's, where cvodes and scipy's Radau agree to 2e-6 of each state's peak.
NONLINEAR_RTOL = 1e-8


def _as_float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def simulate(
    plant: Plant,
    controller: Any,
    scenario: Scenario,
    *,
    output: str = "load_t",
    noise_std: float = 0.0,
    seed: int = 0,
    method: str | None = None,
    substeps: int = 1,
    u0: float | None = None,
    x0: np.ndarray | None = None,
    sensor_noise: Mapping[str, float] | Sequence[float] | None = None,
) -> SimResult:
    """Run one scenario in closed loop with a sampled controller (paper Fig. 4).

    Parameters
    ----------
    plant
        The plant of Eq. 6 (:func:`pavedesign.plant.load_model`).
    controller
        A pavedesign controller (``dt``, ``feedback``, ``reset``, ``step``; see
        :mod:`pavedesign.loop`).
    scenario
        Reference and disturbances (:mod:`pavedesign.scenarios`).
    output
        Controlled output (``"load_t"``: total load in tonne-force).
    noise_std
        Standard deviation of white Gaussian noise on the load sensor, in the unit of
        ``output``.  The measured pressure state carries the same sensor noise (the
        load is the pressure times a constant); other states are measured exactly.
    seed
        Seed of the noise generator.
    method
        ``None`` (default): ``"zoh"`` for an affine plant, ``"integrator"`` for a
        nonlinear one.  ``"zoh"``: exact zero-order-hold model of the plant's
        linearisation at ``dt/substeps`` (for a nonlinear plant about its operating
        point, in deviations from it); ``"integrator"``: the plant's own equations,
        integrated by CasADi's cvodes over ``dt/substeps``.
    substeps
        Plant steps (and records) per controller sample, u and d held over all of them.
    u0, x0
        Initial voltage and state.  Default: ``u0`` = the voltage whose static load is
        ``r(0)`` (clipped to the valve range), ``x0`` = the equilibrium at ``u0``, both of
        the model that runs (the linearisation's for ``"zoh"`` on a nonlinear plant).
    sensor_noise
        For a controller that declares ``measured`` signals (the observer-based DMPC):
        the standard deviation of white Gaussian noise on each, in its unit, by name or
        in the order of ``measured`` (``None``: exact signals).  The signals are
        :math:`C_s x` of *this* plant (:meth:`pavedesign.plant.Plant.linearize` with the
        names) plus the noise, drawn from the run's seeded generator after the
        ``noise_std`` draws; ``pavedesign.estimation.default_sensor_noise(plant)`` is the
        default transducer's.

    Returns
    -------
    SimResult

    Raises
    ------
    SettingsError
        For a controller that does not follow the protocol or invalid options.

    Notes
    -----
    The controller is reset with ``reset(Measurement(0, x0, y0), u0)`` so that it
    starts bumpless from the equilibrium.  The record at ``t_k`` holds the state at
    ``t_k`` and the voltage computed from it and held on ``[t_k, t_{k+1})``.
    """
    loop = as_loop_controller(controller)
    dt, substeps = _check_options(loop, noise_std, method, substeps)
    method = method or ("zoh" if plant.affine else "integrator")
    h = dt / substeps
    sd = plant.linearize(output).discretize(h, warn=False)
    if method == "zoh" and not plant.affine:
        u0, x0 = _linear_start(plant, scenario, dt, output, u0, x0)
    start = LoopStart.of(plant, scenario, dt, output=output, u0=u0, x0=x0)
    n = start.n_steps
    if method == "zoh":
        step_plant = _zoh_stepper(sd, start.d, _deviation_shift(plant, sd))
    else:
        step_plant = _integrator_stepper(plant, h, start.d)
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, noise_std, n + 1) if noise_std > 0 else np.zeros(n + 1)
    signals = _signal_model(plant, loop, sensor_noise, rng, n, output)
    xs, us, ua, ym, tele = _run(
        loop, sd, step_plant, start, noise, noise_std > 0, substeps, signals
    )
    T = n * substeps + 1
    t = np.arange(T) * h
    r = scenario.signals(t)[0] if substeps > 1 else start.r
    # sample k's values are held over its substeps; the last sample has one record
    hold = np.minimum(np.arange(T) // substeps, n)
    return SimResult(
        t=frozen(t), r=frozen(r), y=frozen(xs @ sd.C[0]), u=frozen(us[hold]), x=frozen(xs),
        d=frozen(start.d[hold]), telemetry=_telemetry(tele, hold),
        controller=str(getattr(controller, "name", type(controller).__name__)),
        scenario=scenario.name, dt=dt, output=output, u_applied=frozen(ua[hold]),
        y_measured=frozen(ym[hold]), substeps=substeps, valve_range=start.valve_range,
    )  # fmt: skip


def _check_options(
    loop: Any, noise_std: float, method: str | None, substeps: int
) -> tuple[float, int]:
    """Check the options of :func:`simulate`; the sampling time and substeps."""
    dt = float(loop.dt)
    if not (math.isfinite(dt) and dt > 0):
        raise SettingsError(f"controller dt = {loop.dt!r} must be a positive number of seconds")
    if not (isinstance(noise_std, int | float) and math.isfinite(noise_std) and noise_std >= 0):
        raise SettingsError(f"noise_std = {noise_std!r} must be a finite number >= 0")
    if method not in (None, "zoh", "integrator"):
        raise SettingsError(f"method = {method!r}; choose 'zoh' (exact, linear) or 'integrator'")
    return dt, check_positive_int("substeps", substeps)


def _signal_model(
    plant: Plant,
    loop: Any,
    sensor_noise: Mapping[str, float] | Sequence[float] | None,
    rng: np.random.Generator,
    n: int,
    output: str,
) -> tuple[np.ndarray, np.ndarray, int | None] | None:
    """``(C_s, noise (n + 1, n_s), index of output)`` of a controller's measured signals."""
    measured = getattr(loop, "measured", None)
    if not measured:
        if sensor_noise is not None:
            raise SettingsError(
                "sensor_noise is for a controller that declares measured signals (the "
                "observer-based DMPC); use noise_std for the load sensor"
            )
        return None
    measured = tuple(measured)
    Cs = plant.linearize(measured).C
    if sensor_noise is None:
        std = np.zeros(len(measured))
    elif isinstance(sensor_noise, Mapping):
        unknown = [k for k in sensor_noise if k not in measured]
        if unknown:
            raise SettingsError(
                f"sensor_noise names {unknown}, which the controller does not measure; "
                f"it measures {list(measured)}"
            )
        std = np.array([float(sensor_noise.get(k, 0.0)) for k in measured])
    else:
        std = np.atleast_1d(np.asarray(sensor_noise, dtype=float)).ravel()
        if std.size != len(measured):
            raise SettingsError(
                f"sensor_noise has {std.size} entries; give one standard deviation per "
                f"measured signal {list(measured)}"
            )
    if not (np.all(np.isfinite(std)) and np.all(std >= 0)):
        raise SettingsError(f"sensor_noise = {sensor_noise!r} must be finite numbers >= 0")
    noise = rng.normal(0.0, 1.0, (n + 1, len(measured))) * std
    return Cs, noise, measured.index(output) if output in measured else None


def _linear_start(
    plant: Plant,
    scenario: Scenario,
    dt: float,
    output: str,
    u0: float | None,
    x0: np.ndarray | None,
) -> tuple[float, np.ndarray | None]:
    """``(u0, x0)`` of a nonlinear plant's linearisation in equilibrium at ``r(0)``.

    With :math:`(x_o, u_o, d_o)` the operating point and :math:`A, B, E, c` the
    continuous linearisation, the equilibrium at :math:`u` is
    :math:`x = x_o - A^{-1}(B (u - u_o) + E (d - d_o))`, and ``u0`` the one whose output
    :math:`c x` is ``r(0)`` (clipped to the valve range); a given ``u0`` or ``x0`` is
    kept.
    """
    if x0 is not None and u0 is not None:
        return u0, x0
    sys = plant.linearize(output)
    x_op, u_op = plant.operating_point()
    r0, dd0 = (np.asarray(s)[0] for s in scenario.signals(np.zeros(1)))
    shift = np.linalg.solve(sys.A, sys.E @ dd0)  # d(0) - d_o = the scenario's deviation
    if u0 is None:
        gain = -float(sys.C[0] @ np.linalg.solve(sys.A, sys.B[:, 0]))
        u_free = u_op + (float(r0) - float(sys.C[0] @ (x_op - shift))) / gain
        u0 = float(np.clip(u_free, *plant.valve_range))
    if x0 is None:
        x0 = x_op - np.linalg.solve(sys.A, sys.B[:, 0]) * (u0 - u_op) - shift
    return u0, x0


def _deviation_shift(plant: Plant, sd: StateSpace) -> np.ndarray:
    """The constant of the ZOH step in absolute states, :math:`(I - A_d) x_o - B_d u_o -
    E_d d_o`: zero for an affine plant (Eq. 6 is linear in its own states)."""
    if plant.affine:
        return np.zeros(sd.n_states)
    x_op, u_op = plant.operating_point()
    return x_op - sd.A @ x_op - sd.B[:, 0] * u_op - sd.E @ plant.nominal_disturbance


def _zoh_stepper(
    sd: StateSpace, d: np.ndarray, shift: np.ndarray
) -> Callable[[np.ndarray, float, int], np.ndarray]:
    """``x(k+1) = A_d x(k) + B_d u + E_d d(k) + shift`` over one step of ``sd`` (Eq. 6,
    exact ZOH; ``shift``: :func:`_deviation_shift`)."""
    W = d @ sd.E.T + shift
    Ad, Bd = sd.A, sd.B[:, 0]

    def step_plant(xk: np.ndarray, uk: float, k: int) -> np.ndarray:
        xn = Ad @ xk
        xn += Bd * uk
        xn += W[k]
        return xn

    return step_plant


def _integrator_stepper(
    plant: Plant, h: float, d: np.ndarray
) -> Callable[[np.ndarray, float, int], np.ndarray]:
    """``x(k+1)`` from the CasADi integrator of :meth:`pavedesign.plant.Plant.integrator`
    over ``h``, ``u`` and ``d(k)`` held (for a nonlinear plant at :data:`NONLINEAR_RTOL`)."""
    F = plant.integrator(h) if plant.affine else plant.integrator(
        h, reltol=NONLINEAR_RTOL, abstol=NONLINEAR_RTOL * 1e-2)  # fmt: skip

    def step_plant(xk: np.ndarray, uk: float, k: int) -> np.ndarray:
        return np.array(F(xk, uk, d[k])).reshape(-1)

    return step_plant


def _run(
    loop: Any,
    sd: StateSpace,
    step_plant: Callable[[np.ndarray, float, int], np.ndarray],
    start: LoopStart,
    noise: np.ndarray,
    noisy: bool,
    substeps: int,
    signals: tuple[np.ndarray, np.ndarray, int | None] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict[str, float]]]:
    """The per-sample loop (steps 1-5 of the module docstring); states, inputs, telemetry."""
    lo, hi = start.valve_range
    n, x, u0 = start.n_steps, np.array(start.x0), start.u0
    c = sd.C[0]
    c_pinv = np.linalg.pinv(sd.C)[:, 0]
    T = n * substeps + 1
    xs = np.empty((T, sd.n_states))
    us = np.empty(n + 1)
    ua = np.empty(n + 1)
    ym = np.empty(n + 1)
    tele: list[dict[str, float]] = []

    y0 = float(c @ x)
    Cs, s_noise, i_out = signals if signals is not None else (None, None, None)
    s0 = None if Cs is None else Cs @ x + s_noise[0]  # type: ignore[index]
    loop.reset(Measurement(0.0, x.copy(), y0 + noise[0], s0), u0)
    u_prev = u0
    ctrl_step = loop.step
    ctrl_tele = loop.telemetry
    r_list = start.r.tolist()
    t_list = start.t.tolist()
    for k in range(n + 1):
        i = k * substeps
        xs[i] = x
        yk = float(c @ x) + noise[k]
        xm = x + c_pinv * noise[k] if noisy else x.copy()
        sk = None
        if Cs is not None:
            sk = Cs @ x + s_noise[k]  # type: ignore[index]
            if i_out is not None:
                yk = float(sk[i_out])
        u_cmd = float(ctrl_step(Measurement(t_list[k], xm, yk, sk), r_list[k]))
        u_app = min(max(u_cmd, lo), hi) if math.isfinite(u_cmd) else u_prev
        u_prev = u_app
        us[k], ua[k], ym[k] = u_cmd, u_app, yk
        tele.append(ctrl_tele())
        if k < n:
            for j in range(substeps):
                x = step_plant(x, u_app, k)
                if j < substeps - 1:
                    xs[i + j + 1] = x
    return xs, us, ua, ym, tele


def _telemetry(tele: list[dict[str, float]], hold: np.ndarray) -> dict[str, np.ndarray]:
    """The telemetry by name on the record grid (NaN where a step did not report it)."""
    keys = sorted({key for entry in tele for key in entry})
    telemetry = {}
    for key in keys:
        vals = np.array([_as_float(entry.get(key, math.nan)) for entry in tele])
        telemetry[key] = frozen(vals[hold])
    return telemetry
