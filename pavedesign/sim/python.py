"""Closed-loop simulation of a sampled controller on the plant (paper Fig. 4).

:func:`simulate` runs one :class:`~pavedesign.scenarios.Scenario` with one controller
that follows the protocol of :mod:`pavedesign.loop`.  At every sampling instant
``t_k = k dt`` (``dt`` is the controller's) the simulator

1. measures the plant (the output, and the state for state-feedback controllers),
   optionally with Gaussian noise on the load sensor;
2. asks the controller for the valve voltage ``u(k) = step(measurement, r(k))``;
3. applies it through the valve: clipped to the valve range, a non-finite command
   holds the previous voltage (the actuator never leaves [0, 24] V);
4. holds ``u(k)`` and the disturbance ``d(k)`` over the sample and advances the plant
   by the exact zero-order-hold model of Eq. 6,

   .. math:: x(k+1) = A_d x(k) + B_d u(k) + E_d \\left(d_{nom} + \\Delta d(k)\\right),

   or, with ``method="integrator"``, by the CasADi stiff integrator of
   :meth:`pavedesign.plant.Plant.integrator` (for nonlinear variants of the plant);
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

__all__ = ["simulate"]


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
    method: str = "zoh",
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
        ``"zoh"``: exact zero-order-hold model of the linear plant at ``dt/substeps``;
        ``"integrator"``: the CasADi cvodes integrator over ``dt/substeps``.
    substeps
        Plant steps (and records) per controller sample, u and d held over all of them.
    u0, x0
        Initial voltage and state.  Default: ``u0`` = the voltage whose static load is
        ``r(0)`` (clipped to the valve range), ``x0`` = the equilibrium at ``u0``.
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
    start = LoopStart.of(plant, scenario, dt, output=output, u0=u0, x0=x0)
    n, h = start.n_steps, dt / substeps
    sd = plant.linearize(output).discretize(h, warn=False)
    if method == "zoh":
        step_plant = _zoh_stepper(sd, start.d)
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


def _check_options(loop: Any, noise_std: float, method: str, substeps: int) -> tuple[float, int]:
    """Check the options of :func:`simulate`; the sampling time and substeps."""
    dt = float(loop.dt)
    if not (math.isfinite(dt) and dt > 0):
        raise SettingsError(f"controller dt = {loop.dt!r} must be a positive number of seconds")
    if not (isinstance(noise_std, int | float) and math.isfinite(noise_std) and noise_std >= 0):
        raise SettingsError(f"noise_std = {noise_std!r} must be a finite number >= 0")
    if method not in ("zoh", "integrator"):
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


def _zoh_stepper(sd: StateSpace, d: np.ndarray) -> Callable[[np.ndarray, float, int], np.ndarray]:
    """``x(k+1) = A_d x(k) + B_d u + E_d d(k)`` over one step of ``sd`` (Eq. 6, exact ZOH)."""
    W = d @ sd.E.T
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
    over ``h``, ``u`` and ``d(k)`` held."""
    F = plant.integrator(h)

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
