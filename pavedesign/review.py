"""Design review of a Laguerre DMPC: the checks a user expects before the machine.

:func:`design_checks` returns the review as data (:class:`DesignReview`): :math:`\\Omega`
positive definite, closed-loop stability (Eq. 40), offset-free tracking, the voltage of
the unconstrained law on the paper's step, and the step's settling time and overshoot.
:func:`design_review` does the same and prints it only when given a ``file``.  They
live here, in the analysis layer, not on :class:`~pavedesign.dmpc.DMPCDesign`, because
they simulate (through the one linear simulator, :func:`pavedesign.sim.batch.simulate_loops`):
the design stage never imports the simulation layer (``tests/test_layers.py``).

The step comes from :func:`step_response` (the unconstrained law on the
linear plant, on the controller's samples).  Its settling time and overshoot are taken
where every metric of the package is taken (:mod:`pavedesign.metrics`): on the
continuous-time load recorded every :data:`~pavedesign.metrics.RECORD_DT`, the
plant propagated between the samples by exact ZOH of the continuous model the design
was discretised from (``DMPCDesign.continuous``, recorded by
:func:`~pavedesign.dmpc.design_for_plant`).  ``pavedesign reproduce`` records its runs on
the same grid, so the review and the report give the same numbers for the same design.
A design built from discrete matrices alone (:func:`~pavedesign.dmpc.design_dmpc`) has
no continuous model; its review reads the controller's samples and says so
(``DesignReview.grid``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, TextIO

import numpy as np

from .errors import DesignError
from .lti import Margins, feedback, loop_transfer, margins
from .metrics import overshoot_pct_batch, record_substeps, settling_time_batch
from .sim.batch import simulate_loops

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence

    from .dmpc.design import DMPCDesign
    from .estimation import ObserverDesign
    from .plant import Plant
    from .scenarios import Scenario

__all__ = [
    "DesignReview",
    "ObserverMonteCarlo",
    "StepResponse",
    "design_checks",
    "design_review",
    "observer_monte_carlo",
    "recorded_step",
    "step_response",
]


@dataclass(frozen=True)
class StepResponse:
    """Response of the linear closed loop to a reference step (:func:`step_response`).

    Attributes
    ----------
    t
        Sample times (s), or sample indices when the design has no ``dt``.
    r, y, u
        Reference, output and input at each sample, shapes ``(T,)`` for one
        output/input, ``(T, n)`` otherwise.
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray


@dataclass(frozen=True)
class DesignReview:
    """The design checks of :func:`design_checks`, as data.

    Attributes
    ----------
    omega_min_eigenvalue, omega_condition
        Smallest eigenvalue and 2-norm condition number of :math:`\\Omega`.
    omega_positive_definite
        Whether :math:`\\Omega \\succ 0` (always, for ``r_w > 0``).
    spectral_radius, stable
        :math:`\\max |\\lambda(A_e - B_e K)|` and whether it is ``< 1``.
    dc_gain, offset_free
        Closed-loop steady-state gain from ``r`` to ``y`` (the largest deviation from
        the identity for several outputs) and whether it equals one to ``1e-6``.
    r0, r1, u0
        The step examined and the voltage the plant is held at before it.
    u_peak, u_low
        Largest and smallest input of the unconstrained law over the step.
    valve_range, within_valve_range
        The valve's range (V) and whether ``[u_low, u_peak]`` lies inside it.
    settling_time, overshoot_pct
        2 % settling time (s, :func:`pavedesign.metrics.settling_time`, ``inf`` when not
        settled) and overshoot (%) of the first output on the step, on ``grid``.
    grid, grid_dt
        Where those two were read: ``"record"`` (the continuous plant every
        ``grid_dt`` = :data:`~pavedesign.metrics.RECORD_DT`, as ``pavedesign
        reproduce``) or ``"samples"`` (the controller's samples, for a design without a
        continuous model).
    margins
        Margins of the loop broken at the plant input on the design's own model
        (:func:`pavedesign.lti.margins` of :func:`pavedesign.lti.loop_transfer`, as
        :func:`pavedesign.analysis.loop`); ``None`` for a design with several inputs.
    """

    omega_min_eigenvalue: float
    omega_condition: float
    omega_positive_definite: bool
    spectral_radius: float
    stable: bool
    dc_gain: float
    offset_free: bool
    r0: float
    r1: float
    u0: float
    u_peak: float
    u_low: float
    valve_range: tuple[float, float]
    within_valve_range: bool
    settling_time: float
    overshoot_pct: float
    grid: str = "record"
    grid_dt: float = math.nan
    margins: Margins | None = None

    @property
    def ok(self) -> bool:
        """All checks pass (PD Omega, stable, offset-free, inside the valve range)."""
        return (
            self.omega_positive_definite
            and self.stable
            and self.offset_free
            and self.within_valve_range
        )

    def __str__(self) -> str:
        def mark(flag: bool) -> str:
            return "ok  " if flag else "FAIL"

        lo, hi = self.valve_range
        where = (
            f"on the continuous load every {self.grid_dt:g} s"
            if self.grid == "record"
            else "on the controller's samples (no continuous model)"
        )
        ts = f"{self.settling_time:.3g} s" if math.isfinite(self.settling_time) else "not settled"
        lines = [
            "Laguerre DMPC design review",
            f"  [{mark(self.omega_positive_definite)}] Omega positive definite: "
            f"min eigenvalue {self.omega_min_eigenvalue:.4g}, condition {self.omega_condition:.4g}",
            f"  [{mark(self.stable)}] closed loop stable: spectral radius "
            f"{self.spectral_radius:.6f}",
            f"  [{mark(self.offset_free)}] offset-free: steady-state gain r -> y = "
            f"{self.dc_gain:.12g}",
            f"  [{mark(self.within_valve_range)}] step {self.r0:g} -> {self.r1:g}: unconstrained "
            f"u in [{self.u_low:.4g}, {self.u_peak:.4g}] V (from {self.u0:.4g} V), valve "
            f"[{lo:g}, {hi:g}] V",
            f"         settling (2 %) {ts}, overshoot {self.overshoot_pct:.3g} % ({where})",
        ]
        if self.margins is not None:
            lines.append(f"  loop at the plant input: {self.margins.summary()}")
        return "\n".join(lines)


def step_response(
    design: DMPCDesign,
    r0: float = 0.5,
    r1: float = 4.0,
    *,
    n_samples: int | None = None,
    u0: float | np.ndarray | None = None,
) -> StepResponse:
    """Unconstrained closed loop on the linear plant for a reference step at ``k = 0``.

    The plant starts in equilibrium at output ``r0`` with input ``u0`` (default
    :meth:`DMPCDesign.equilibrium_input`), the controller bumpless from it; the receding-horizon
    law :math:`\\Delta u(k) = -K_x \\Delta x_m(k) - K_y (y(k) - r_1)` is applied
    unclamped.

    Parameters
    ----------
    design
        The design (its law, :meth:`DMPCDesign.law`, and plant model).
    r0, r1
        Output before and after the step.
    n_samples
        Length (default ``max(10 Np, 200)``).
    u0
        Input before the step.

    Returns
    -------
    StepResponse
        On the controller's samples; run through the one linear simulator,
        :func:`pavedesign.sim.batch.simulate_loops`.
    """
    T = max(10 * design.Np, 200) if n_samples is None else int(n_samples)
    if T < 2:
        raise DesignError(f"n_samples = {n_samples} must be >= 2")
    u_prev = design.equilibrium_input(r0) if u0 is None else np.atleast_1d(u0).astype(float)
    x = np.linalg.solve(np.eye(design.n_x) - design.Ad, design.Bd @ u_prev)
    r = np.full(design.n_y, float(r1)) if np.ndim(r1) == 0 else np.asarray(r1, float)
    res = simulate_loops(
        design.plant_model(),
        design.law(),
        np.broadcast_to(r[:, None], (design.n_y, T)),
        x0=x,
        z0=np.concatenate([x, u_prev]),
        y_offset=design.y_offset,
    )
    ys = res.y[0].reshape(design.n_y, T).T  # (T, n_y)
    us = res.u[0].reshape(design.n_u, T).T
    t = np.arange(T) * (design.dt if design.dt is not None else 1.0)
    squeeze_y = ys[:, 0] if design.n_y == 1 else ys
    squeeze_u = us[:, 0] if design.n_u == 1 else us
    return StepResponse(t, np.broadcast_to(r, ys.shape).copy().squeeze(), squeeze_y, squeeze_u)


def recorded_step(
    design: DMPCDesign, resp: StepResponse, u_before: float | np.ndarray
) -> tuple[np.ndarray, np.ndarray, str]:
    """The first output of a step response on the metrics' grid.

    With the design's continuous model, the plant is propagated between the samples by
    exact ZOH with the held inputs ``resp.u``, every ``dt / record_substeps(dt)``:

    .. math::
        x(kT + jh) = e^{A jh} x(kT) + \\int_0^{jh} e^{A s} ds\\, B\\, u(k), \\quad
        y = C x + y_{offset}

    starting in the equilibrium of ``u_before`` (the input before the step, as
    :func:`step_response`); at the samples it equals ``resp.y``.  Without a
    continuous model (or ``dt``): the samples.

    Returns
    -------
    (t, y, grid)
        Time (s), first output and ``"record"`` or ``"samples"``.
    """
    y_samples = np.asarray(resp.y, dtype=float)
    y_samples = y_samples if y_samples.ndim == 1 else y_samples[:, 0]
    cont = getattr(design, "continuous", None)
    if cont is None or design.dt is None:
        return np.asarray(resp.t, dtype=float), y_samples, "samples"
    dt = float(design.dt)
    M = record_substeps(dt)
    h = dt / M
    fine = cont.discretize(h, warn=False)
    Ah, Bh, C = fine.A, fine.B, np.asarray(cont.C)[:1]
    n = Ah.shape[0]
    # P[j] = Ah^j, G[j] = sum_{i<j} Ah^i Bh: the ZOH over j record steps
    P = np.empty((M + 1, n, n))
    G = np.empty((M + 1, n, Bh.shape[1]))
    P[0], G[0] = np.eye(n), 0.0
    for j in range(M):
        P[j + 1] = Ah @ P[j]
        G[j + 1] = G[j] + P[j] @ Bh
    u = np.asarray(resp.u, dtype=float).reshape(len(resp.t), -1)
    T = u.shape[0]
    x = np.empty((T, n))
    u_prev = np.atleast_1d(np.asarray(u_before, dtype=float))
    x[0] = np.linalg.solve(np.eye(n) - design.Ad, design.Bd @ u_prev)
    for k in range(T - 1):
        x[k + 1] = P[M] @ x[k] + G[M] @ u[k]
    # y at kT + jh for j = 0 .. M - 1, then the last sample
    Xf = np.einsum("jab,kb->kja", P[:M], x) + np.einsum("jab,kb->kja", G[:M], u)
    yf = (Xf[:-1].reshape(-1, n) @ C.T)[:, 0]
    y = np.concatenate([yf, [float(C[0] @ x[-1])]]) + design.y_offset
    t = np.arange(y.size) * h
    return t, y, "record"


def design_checks(
    design: DMPCDesign,
    r0: float = 0.5,
    r1: float = 4.0,
    *,
    u0: float | None = None,
    n_samples: int | None = None,
) -> DesignReview:
    """The design checks as data (see :class:`DesignReview`); prints nothing.

    Parameters
    ----------
    design
        The design to review.
    r0, r1
        Reference step examined (default the paper's 0.5 t -> 4 t).
    u0
        Input before the step (default :meth:`DMPCDesign.equilibrium_input` of ``r0``).
    n_samples
        Length of the step simulation (default that of
        :func:`step_response`).

    Returns
    -------
    DesignReview

    Notes
    -----
    Stability is that of Eq. 40, :math:`\\rho(A_e - B_e K_{mpc}) < 1`; the steady-state
    gain is :meth:`DMPCDesign.dc_gain`.
    """
    w = np.linalg.eigvalsh(design.Omega)
    dc = design.dc_gain()
    dc_dev = float(np.max(np.abs(dc - np.eye(design.n_y))))
    dc_val = float(dc[0, 0]) if design.n_y == 1 else 1.0 + dc_dev
    resp = step_response(design, r0, r1, n_samples=n_samples, u0=u0)
    u = np.asarray(resp.u)
    lo, hi = design.valve_range
    rho = design.spectral_radius
    u_before = design.equilibrium_input(r0) if u0 is None else np.atleast_1d(u0).astype(float)
    u_start = float(np.ravel(u_before)[0])
    t, y, grid = recorded_step(design, resp, u_before)
    finite = bool(np.all(np.isfinite(u)) and np.all(np.isfinite(y)))
    if finite:
        ts = float(settling_time_batch(t, y, y_final=float(r1), y_initial=float(r0))[0])
        os_ = float(overshoot_pct_batch(y, y_final=float(r1), y_initial=float(r0))[0])
    else:  # an unstable response has neither
        ts, os_ = math.inf, math.inf
    return DesignReview(
        omega_min_eigenvalue=float(w[0]),
        omega_condition=float(w[-1] / w[0]) if w[0] > 0 else math.inf,
        omega_positive_definite=bool(w[0] > 0),
        spectral_radius=rho,
        stable=bool(rho < 1.0),
        dc_gain=dc_val,
        offset_free=bool(dc_dev < 1e-6),
        r0=float(r0),
        r1=float(r1),
        u0=u_start,
        u_peak=float(np.max(u)) if finite else math.inf,
        u_low=float(np.min(u)) if finite else -math.inf,
        valve_range=(float(lo), float(hi)),
        within_valve_range=bool(finite and np.min(u) >= lo and np.max(u) <= hi),
        settling_time=ts,
        overshoot_pct=os_,
        grid=grid,
        grid_dt=float(t[1] - t[0]),
        margins=margins(loop_transfer(design.plant_model(), design.law()))
        if design.n_u == 1
        else None,
    )


def design_review(
    design: DMPCDesign,
    r0: float = 0.5,
    r1: float = 4.0,
    *,
    u0: float | None = None,
    n_samples: int | None = None,
    file: TextIO | None = None,
) -> DesignReview:
    """:func:`design_checks`, printed to ``file`` when one is given (``sys.stdout`` to show it).

    Parameters
    ----------
    design, r0, r1, u0, n_samples
        As :func:`design_checks`.
    file
        Where to print the review (default: nowhere; ``print(design_review(design))`` shows it).

    Returns
    -------
    DesignReview
    """
    rev = design_checks(design, r0, r1, u0=u0, n_samples=n_samples)
    if file is not None:
        print(str(rev), file=file)
    return rev


@dataclass(frozen=True)
class ObserverMonteCarlo:
    """Output feedback against full-state feedback over Monte Carlo plants.

    Every loop is designed on the nominal plant and run on each perturbed plant
    (:func:`pavedesign.scenarios.perturbed_plants`) on the same scenario, by the
    vectorised linear simulator (:func:`pavedesign.sim.batch.simulate_loops`, the valve
    clamp included): the observer-based law of
    :meth:`pavedesign.estimation.ObserverDesign.law` reading the measured signals
    exactly, and the full-state law of :meth:`pavedesign.dmpc.DMPCDesign.law`.

    Attributes
    ----------
    spectral_radius
        ``(R,)``: spectral radius of each plant's linear closed loop with the observer
        (:meth:`~pavedesign.estimation.ObserverDesign.closed_loop` on the plant).
    spectral_radius_full_state
        ``(R,)``: the same for full-state feedback.
    steady_state_error
        ``(R,)``: mean load error over the last ``window_s`` (t), observer loop.
    iae, iae_full_state
        ``(R,)``: IAE of each loop (t s, :func:`pavedesign.metrics.iae_batch`).
    u_min, u_max
        Lowest and highest valve voltage of the observer loops (V, after the clamp).
    setpoint, window_s
        The final set-point (t) and the averaging window (s).
    """

    spectral_radius: np.ndarray
    spectral_radius_full_state: np.ndarray
    steady_state_error: np.ndarray
    iae: np.ndarray
    iae_full_state: np.ndarray
    u_min: float
    u_max: float
    setpoint: float
    window_s: float

    @property
    def worst_spectral_radius(self) -> float:
        """The largest spectral radius over the plants (< 1: robustly stable)."""
        return float(np.max(self.spectral_radius))

    @property
    def worst_steady_state_error_pct(self) -> float:
        """``max |e_ss| / r`` over the plants, in % of the set-point."""
        return float(np.max(np.abs(self.steady_state_error)) / abs(self.setpoint) * 100.0)

    @property
    def iae_ratio(self) -> np.ndarray:
        """``(R,)``: IAE with the observer over IAE with full-state feedback."""
        return self.iae / self.iae_full_state

    def summary(self) -> str:
        """One line of the figures."""
        ratio = self.iae_ratio
        return (
            f"{self.spectral_radius.size} plants: worst spectral radius "
            f"{self.worst_spectral_radius:.5f} (full state "
            f"{np.max(self.spectral_radius_full_state):.5f}), worst steady-state error "
            f"{self.worst_steady_state_error_pct:.4f} % of {self.setpoint:g} t, IAE / "
            f"full-state IAE mean {ratio.mean():.4f} (max {ratio.max():.4f}), u in "
            f"[{self.u_min:.3f}, {self.u_max:.3f}] V"
        )


def observer_monte_carlo(
    plants: Sequence[Plant],
    observer: ObserverDesign,
    *,
    scenario: Scenario | None = None,
    window_s: float = 5.0,
) -> ObserverMonteCarlo:
    """Run the observer-based and the full-state DMPC on many plants.

    Parameters
    ----------
    plants
        The true plants (e.g. :func:`pavedesign.scenarios.perturbed_plants` of the
        nominal one); each starts in its equilibrium at the voltage whose static load is
        ``r(0)`` (clipped to the valve range).
    observer
        The observer (its ``design`` is the DMPC) designed on the nominal plant.
    scenario
        Default :func:`pavedesign.scenarios.step_scenario` (0.5 -> 4 t at 1 s, 60 s).
    window_s
        Window of the steady-state error at the end of the run (s).

    Returns
    -------
    ObserverMonteCarlo
    """
    from .dmpc import DMPCController
    from .metrics import iae_batch, steady_state_error_batch
    from .scenarios import step_scenario
    from .sim import run

    design = observer.design
    if design.dt is None:
        raise DesignError("the design has no dt; use design_for_plant")
    dt = float(design.dt)
    sc = step_scenario() if scenario is None else scenario
    seq = list(plants)
    if not seq:
        raise DesignError("plants is empty; give at least one Plant")
    out = design.output_name
    obs = lambda: DMPCController(design, observer=observer, clamp=True)  # noqa: E731
    res_o = run(obs, sc, plants=seq, engine="batch", output=out)
    res_f = run(lambda: DMPCController(design, clamp=True), sc, plants=seq, engine="batch",
                output=out)  # fmt: skip
    t, r = res_o.t, sc.signals(res_o.t)[0]
    E_o = res_o.y - r[None, :]
    E_f = res_f.y - r[None, :]
    rho = np.array([observer.review([p])["worst_spectral_radius"] for p in seq])
    rho_f = np.array(
        [
            float(np.max(np.abs(feedback(p.linearize(out).discretize(dt, warn=False),
                                         design.law()).poles)))
            for p in seq
        ]
    )  # fmt: skip
    return ObserverMonteCarlo(
        spectral_radius=rho,
        spectral_radius_full_state=rho_f,
        steady_state_error=steady_state_error_batch(t, E_o, window_s=window_s),
        iae=iae_batch(t, E_o),
        iae_full_state=iae_batch(t, E_f),
        u_min=float(np.min(res_o.u)),
        u_max=float(np.max(res_o.u)),
        setpoint=float(r[-1]),
        window_s=float(window_s),
    )
