"""The load scenarios of the paper's Section III (and two beyond it).

A :class:`Scenario` is a frozen description of one closed-loop experiment: how long
it lasts, the reference load ``r(t)`` (total load of both cylinders, tonne-force by
default) and the deviation of the disturbance inputs ``d = (Q_B, F_d)`` of Eq. 6
from their nominal value ``[Q_B, 0]``.  Both are vectorised functions of time, so
the simulator, the batch path and the plots evaluate the same signals.

The paper shows a step (Fig. 5, 7, 10-12), a block (Fig. 6, 8) and a disturbance in
system pressure (Fig. 9) but gives no magnitudes; the defaults below are stated in
``docs/simulation.md`` and chosen inside the machine's range of 0.5 to 8 t
(Section II.A):

===============  ==========================================================
``step``         0.5 t -> 4 t at t = 1 s, 60 s
``block``        0.5 t -> 4 t at t = 1 s, back to 0.5 t at t = 41 s, 80 s
``disturbance``  4 t held; pump flow -50 % (-0.18 L/s) at 5 s; a 2500 N
                 reaction force on the piston at 30 s; 60 s
``wheel_pass``   haversine load pulses 0.5 t -> 4 t, 5 s wide, every 10 s
===============  ==========================================================
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .checks import check_finite, check_fraction, check_scenario_loads, check_scenario_times
from .errors import SettingsError
from .plant import Plant

__all__ = [
    "LoopStart",
    "N_DISTURBANCES",
    "Scenario",
    "TABLE_I_PARAMETERS",
    "block_scenario",
    "disturbance_scenario",
    "paper_scenarios",
    "perturbed_plants",
    "step_scenario",
    "wheel_pass_scenario",
]


#: Number of disturbance inputs (Q_B, F_d) of Eq. 6.
N_DISTURBANCES = 2


def _zero_disturbance(t: np.ndarray) -> np.ndarray:
    return np.zeros((np.size(t), N_DISTURBANCES))


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment.

    Attributes
    ----------
    name
        Short name (``"step"``, ``"block"``, ``"disturbance"``, ``"wheel_pass"``).
    duration_s
        Simulated time (s); the run covers ``0 <= t <= duration_s``.
    reference
        ``reference(t) -> r`` (same shape as ``t``), the set-point of the controlled
        output (total load in tonne-force unless the simulation chooses another output).
    disturbance
        ``disturbance(t) -> (len(t), 2)`` array: the deviation of ``(Q_B, F_d)`` from the
        nominal ``[Q_B, 0]`` (m^3/s and N), held constant over each sample.
    description
        One line for plots and the report.
    magnitudes
        The scenario's parameters by name, for the docs and the report.
    """

    name: str
    duration_s: float
    reference: Callable[[np.ndarray], np.ndarray]
    disturbance: Callable[[np.ndarray], np.ndarray] = _zero_disturbance
    description: str = ""
    magnitudes: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise SettingsError(f"Scenario name = {self.name!r} must be a non-empty string")
        if not (isinstance(self.duration_s, int | float) and math.isfinite(self.duration_s)):
            raise SettingsError(f"duration_s = {self.duration_s!r} must be a finite number of s")
        if self.duration_s <= 0:
            raise SettingsError(f"duration_s = {self.duration_s!r} must be > 0 s")
        if not callable(self.reference) or not callable(self.disturbance):
            raise SettingsError("reference and disturbance must be callables of t (np.ndarray)")

    def signals(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate ``(r(t), d_dev(t))`` and check their shapes and finiteness.

        Returns
        -------
        (r, d_dev)
            Reference, shape ``(T,)``, and disturbance deviation, shape ``(T, 2)``.

        Raises
        ------
        SettingsError
            When a signal has the wrong shape or is not finite.
        """
        t = np.asarray(t, dtype=float)
        r = np.asarray(self.reference(t), dtype=float)
        d = np.asarray(self.disturbance(t), dtype=float)
        if r.shape != t.shape:
            raise SettingsError(
                f"scenario {self.name!r}: reference(t) has shape {r.shape}, expected {t.shape}"
            )
        if d.shape != (t.size, N_DISTURBANCES):
            raise SettingsError(
                f"scenario {self.name!r}: disturbance(t) has shape {d.shape}, expected "
                f"({t.size}, {N_DISTURBANCES}) for (Q_B [m^3/s], F_d [N])"
            )
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(d))):
            raise SettingsError(f"scenario {self.name!r}: reference or disturbance not finite")
        return r, d


@dataclass(frozen=True)
class LoopStart:
    """The start of one closed-loop run: sample grid, signals and initial point.

    Every engine of :mod:`pavedesign.sim`, codegen's example tables and the tuning and
    report runs take their start from here.  Arrays are read-only.

    Attributes
    ----------
    t
        Sampling instants ``k dt``, ``(T,)``, ``T = round(duration / dt) + 1``.
    r
        Reference on ``t``, ``(T,)``.
    d
        Total disturbance ``(Q_B, F_d)`` of Eq. 6 on ``t``: the plant's nominal value plus
        the scenario's deviation, ``(T, 2)``, held over each sample.
    u0
        Initial valve voltage (V): the voltage whose static load is ``r(0)``, clipped to
        the valve range, unless given.
    x0
        Initial state: the equilibrium at ``u0`` and ``d(0)``, unless given, ``(n,)``.
    dt
        Controller sampling time (s).
    valve_range
        The plant's valve range (V).
    """

    t: np.ndarray
    r: np.ndarray
    d: np.ndarray
    u0: float
    x0: np.ndarray
    dt: float
    valve_range: tuple[float, float]

    @classmethod
    def of(
        cls,
        plant: Plant,
        scenario: Scenario,
        dt: float,
        *,
        output: str = "load_t",
        u0: float | None = None,
        x0: np.ndarray | None = None,
    ) -> LoopStart:
        """The start of ``scenario`` on ``plant`` sampled at ``dt`` (s).

        Raises
        ------
        SettingsError
            For a ``dt`` that is not a positive number, a scenario shorter than ``dt``,
            a ``u0`` outside the valve range or an ``x0`` of the wrong size.
        """
        if not (isinstance(dt, numbers.Real) and math.isfinite(dt) and dt > 0):
            raise SettingsError(f"dt = {dt!r} must be a positive number of seconds")
        dt = float(dt)
        n = int(round(scenario.duration_s / dt))
        if n < 1:
            raise SettingsError(
                f"scenario {scenario.name!r} lasts {scenario.duration_s} s, shorter than "
                f"dt = {dt} s"
            )
        t = np.arange(n + 1) * dt
        r, d_dev = scenario.signals(t)
        d = plant.nominal_disturbance + d_dev
        lo, hi = (float(v) for v in plant.valve_range)
        if u0 is None:
            u0 = float(np.clip(plant.voltage_for_load(float(r[0]), output), lo, hi))
        elif not (math.isfinite(u0) and lo <= u0 <= hi):
            raise SettingsError(f"u0 = {u0!r} V must lie in the valve range [{lo}, {hi}] V")
        x_eq = plant.steady_state(u0, d[0])
        x = x_eq if x0 is None else np.array(x0, dtype=float).reshape(-1)
        if x.shape != x_eq.shape or not np.all(np.isfinite(x)):
            raise SettingsError(f"x0 must be a finite vector of {x_eq.size} states, got {x0!r}")
        return cls(_frozen(t), _frozen(r), _frozen(d), float(u0), _frozen(x), float(dt), (lo, hi))

    @property
    def n_steps(self) -> int:
        """Number of plant steps ``T - 1``."""
        return int(self.t.size - 1)


def _frozen(a: np.ndarray) -> np.ndarray:
    arr = np.array(a, dtype=float)
    arr.setflags(write=False)
    return arr


def step_scenario(
    r0: float = 0.5, r1: float = 4.0, t_step: float = 1.0, duration_s: float = 60.0
) -> Scenario:
    """Set-point step (paper Fig. 5, 7, 10, 11, 12).

    .. math:: r(t) = r_0 + (r_1 - r_0)\\,\\mathbb{1}[t \\ge t_{step}]

    Parameters
    ----------
    r0, r1
        Load before and after the step (t).
    t_step
        Time of the step (s); the plant starts in equilibrium at ``r0``.
    duration_s
        Length of the run (s).
    """
    check_scenario_loads(r0=r0, r1=r1)
    check_scenario_times(t_step=t_step)
    if t_step >= duration_s:
        raise SettingsError(f"t_step = {t_step} s must lie before duration_s = {duration_s} s")

    def reference(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where(t >= t_step, r1, r0).astype(float)

    return Scenario(
        "step",
        float(duration_s),
        reference,
        description=f"step {r0:g} t -> {r1:g} t at {t_step:g} s",
        magnitudes={"r0_t": r0, "r1_t": r1, "t_step_s": t_step},
    )


def block_scenario(
    r0: float = 0.5,
    r1: float = 4.0,
    t_on: float = 1.0,
    t_off: float = 41.0,
    duration_s: float = 80.0,
) -> Scenario:
    """Rectangular load pulse: a rise and a fall, positive and negative errors (Fig. 6, 8).

    .. math:: r(t) = r_0 + (r_1 - r_0)\\,\\mathbb{1}[t_{on} \\le t < t_{off}]

    Parameters
    ----------
    r0, r1
        Base and pulse load (t).
    t_on, t_off
        Start and end of the pulse (s), ``t_on < t_off < duration_s``.
    duration_s
        Length of the run (s).
    """
    check_scenario_loads(r0=r0, r1=r1)
    check_scenario_times(t_on=t_on, t_off=t_off)
    if not t_on < t_off < duration_s:
        raise SettingsError(
            f"need t_on < t_off < duration_s, got {t_on} s, {t_off} s, {duration_s} s"
        )

    def reference(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        return np.where((t >= t_on) & (t < t_off), r1, r0).astype(float)

    return Scenario(
        "block",
        float(duration_s),
        reference,
        description=f"block {r0:g} t -> {r1:g} t over [{t_on:g}, {t_off:g}) s",
        magnitudes={"r0_t": r0, "r1_t": r1, "t_on_s": t_on, "t_off_s": t_off},
    )


def disturbance_scenario(
    r: float = 4.0,
    *,
    t_pump: float = 5.0,
    dQ_B: float = -0.18e-3,
    t_force: float = 30.0,
    F_d: float = 2500.0,
    duration_s: float = 60.0,
) -> Scenario:
    """Constant load under disturbances of the system pressure (paper Fig. 9).

    The paper names the pump, the oil volume in the actuator and the tyre-pavement
    reaction as causes.  Two of them enter Eq. 6 directly: a step in the pump flow
    ``Q_B`` (the affine term of the pressure equation) and an external force ``F_d``
    on the piston (the reaction of the pavement).

    .. math::
        \\Delta d(t) = \\left(\\Delta Q_B\\,\\mathbb{1}[t \\ge t_{pump}],\\;
        F_d\\,\\mathbb{1}[t \\ge t_{force}]\\right)

    Parameters
    ----------
    r
        Constant load set-point (t); the plant starts in equilibrium there.
    t_pump, dQ_B
        Time (s) and size (m^3/s) of the pump-flow step (default: the pump loses half
        of its 0.36 L/s).
    t_force, F_d
        Time (s) and size (N) of the reaction-force step (default 2500 N, a static
        load change of about -0.38 t in open loop).
    duration_s
        Length of the run (s).
    """
    check_scenario_loads(r=r)
    check_scenario_times(t_pump=t_pump, t_force=t_force)
    check_finite("dQ_B", dQ_B, error=SettingsError)
    check_finite("F_d", F_d, error=SettingsError)
    if max(t_pump, t_force) >= duration_s:
        raise SettingsError(
            f"disturbance times {t_pump} s and {t_force} s must lie before {duration_s} s"
        )

    def reference(t: np.ndarray) -> np.ndarray:
        return np.full(np.shape(t), float(r))

    def disturbance(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float).reshape(-1)
        d = np.zeros((t.size, N_DISTURBANCES))
        d[:, 0] = np.where(t >= t_pump, dQ_B, 0.0)
        d[:, 1] = np.where(t >= t_force, F_d, 0.0)
        return d

    return Scenario(
        "disturbance",
        float(duration_s),
        reference,
        disturbance,
        description=(
            f"{r:g} t held; pump flow {dQ_B * 1e3:+g} L/s at {t_pump:g} s; "
            f"reaction force {F_d:g} N at {t_force:g} s"
        ),
        magnitudes={
            "r_t": r,
            "t_pump_s": t_pump,
            "dQ_B_m3_s": dQ_B,
            "t_force_s": t_force,
            "F_d_N": F_d,
        },
    )


def wheel_pass_scenario(
    r_base: float = 0.5,
    r_peak: float = 4.0,
    *,
    period_s: float = 10.0,
    width_s: float = 5.0,
    t_first: float = 1.0,
    duration_s: float = 60.0,
) -> Scenario:
    """Repeated haversine load pulses, like the machine's wheel passes (beyond the paper).

    Each pass ``i`` starts at :math:`t_i = t_{first} + i P` and lasts ``width_s``:

    .. math::
        r(t) = r_{base} + (r_{peak} - r_{base})
        \\sin^2\\!\\left(\\frac{\\pi (t - t_i)}{w}\\right), \\quad t_i \\le t < t_i + w

    and ``r_base`` between passes.

    Parameters
    ----------
    r_base, r_peak
        Load between passes and at the top of a pass (t).
    period_s
        Time between the starts of two passes (s).
    width_s
        Duration of one pulse (s), ``0 < width_s <= period_s``.
    t_first
        Start of the first pass (s).
    duration_s
        Length of the run (s).
    """
    check_scenario_loads(r_base=r_base, r_peak=r_peak)
    check_scenario_times(t_first=t_first)
    if not (math.isfinite(period_s) and math.isfinite(width_s) and 0 < width_s <= period_s):
        raise SettingsError(
            f"need 0 < width_s <= period_s, got width_s = {width_s!r}, period_s = {period_s!r}"
        )
    if t_first >= duration_s:
        raise SettingsError(f"t_first = {t_first} s must lie before duration_s = {duration_s} s")

    def reference(t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        tau = np.mod(t - t_first, period_s)
        on = (t >= t_first) & (tau < width_s)
        return r_base + (r_peak - r_base) * np.where(on, np.sin(np.pi * tau / width_s) ** 2, 0.0)

    return Scenario(
        "wheel_pass",
        float(duration_s),
        reference,
        description=(
            f"haversine passes {r_base:g} t -> {r_peak:g} t, {width_s:g} s wide, "
            f"every {period_s:g} s"
        ),
        magnitudes={
            "r_base_t": r_base,
            "r_peak_t": r_peak,
            "period_s": period_s,
            "width_s": width_s,
            "t_first_s": t_first,
        },
    )


def paper_scenarios() -> dict[str, Scenario]:
    """The three scenarios of Section III by name: ``step``, ``block``, ``disturbance``."""
    return {s.name: s for s in (step_scenario(), block_scenario(), disturbance_scenario())}


#: The parameters of the paper's Table I (perturbed by :func:`perturbed_plants`).
TABLE_I_PARAMETERS: tuple[str, ...] = (
    "M",
    "m",
    "K_Q",
    "K_l",
    "V_b",
    "beta_e",
    "k_e",
    "A_2",
    "B_c",
    "k_q",
    "k_c1",
    "A",
    "B_s",
    "k_s",
    "k_v",
)


def perturbed_plants(
    plant: Plant,
    n: int = 100,
    *,
    rel_spread: float = 0.1,
    seed: int = 0,
    names: tuple[str, ...] = TABLE_I_PARAMETERS,
) -> list[Plant]:
    """Plants whose Table I values are perturbed at random (parameter uncertainty).

    Each parameter ``p_i`` of ``names`` is multiplied by an independent factor drawn
    uniformly from ``[1 - rel_spread, 1 + rel_spread]``:

    .. math:: \\tilde p_i = p_i (1 + \\delta_i), \\quad \\delta_i \\sim U(-s, s)

    Parameters
    ----------
    plant
        The nominal plant.
    n
        Number of plants.
    rel_spread
        Half-width ``s`` of the relative perturbation, ``0 <= s < 1``.
    seed
        Seed of the random generator.
    names
        Parameters to perturb (default: all of Table I).

    Returns
    -------
    list of Plant
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SettingsError(f"n = {n!r} must be an integer >= 1")
    check_fraction("rel_spread", rel_spread, allow_zero=True, what="e.g. 0.1 for 10 %")
    unknown = [p for p in names if p not in plant.spec.params]
    if unknown:
        raise SettingsError(f"unknown parameters {unknown}; choose from {list(plant.spec.params)}")
    rng = np.random.default_rng(seed)
    base = dict(plant.spec.params)
    out = []
    for _ in range(n):
        params = dict(base)
        for p, f in zip(names, rng.uniform(-rel_spread, rel_spread, len(names)), strict=True):
            params[p] = base[p] * (1.0 + f)
        spec = dataclasses.replace(plant.spec, params=MappingProxyType(params))
        out.append(Plant(spec))
    return out
