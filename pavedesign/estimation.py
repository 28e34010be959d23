"""Observers for the output-feedback DMPC: Kalman filter and pole placement.

The paper's DMPC "requires the feedback of all system state variables"; a machine
measures the load (a pressure transducer) and perhaps the piston stroke.  Following
Wang (2009), Section 1.6, the observer estimates the state of the DMPC's *augmented*
model from the measured signals, so that the loop keeps the integral action of the
velocity form (offset-free under constant disturbances and model errors).

Conventions (the generated C reproduces them exactly)
-----------------------------------------------------
Measured signals :math:`z = C_s x_m` (``n_s`` of them, names of
:meth:`pavedesign.plant.Plant.output_names`, in the order of ``measured``).  The
observer's model is Wang's augmented model of :math:`(A_m, B_m, C_s)`, state
:math:`\\chi = [\\Delta x_m;\\ z]` (``n_o = n + n_s``):

.. math::
    A_o = \\begin{bmatrix} A_m & 0 \\\\ C_s A_m & I \\end{bmatrix}, \\quad
    B_o = \\begin{bmatrix} B_m \\\\ C_s B_m \\end{bmatrix}, \\quad
    C_o = [0,\\ I],

so that :math:`\\chi(k+1) = A_o \\chi(k) + B_o \\Delta u(k)`,
:math:`z(k) = C_o \\chi(k)`.  For load-only feedback (the default) this *is* the DMPC's
augmented model :math:`(A_e, B_e, C_e)`.  The controlled output is
:math:`y = M z` (:attr:`ObserverDesign.M`, least squares, exact: the controlled output
must be a combination of the measured signals, else no loop is offset-free).

The gain ``L`` is in *filter* (current-estimator) form, one sample:

.. math::
    \\hat\\chi(k|k) &= \\bar\\chi(k) + L\\,(z(k) - C_o \\bar\\chi(k))
        \\quad\\text{(correction; skipped for a NaN measurement)} \\\\
    \\Delta u(k) &= -K_x \\Delta\\hat x_m(k|k) - K_y (M \\hat z(k|k) - r(k)) \\\\
    u(k) &= \\mathrm{sat}(u(k-1) + \\Delta u(k)) \\\\
    \\bar\\chi(k+1) &= A_o \\hat\\chi(k|k) + B_o (u(k) - u(k-1))
        \\quad\\text{(prediction with the applied increment)}

with :math:`\\bar\\chi(k) = \\hat\\chi(k|k-1)`.  The predictor-form gain is
:math:`A_o L`; the observer's eigenvalues are those of
:math:`A_o - A_o L C_o = A_o (I - L C_o)`.  As a law in measurement form
(:func:`pavedesign.lti.feedback`) it has state :math:`[\\bar\\chi; u(k-1)]` and input
:math:`[z; r; u_a]` (:meth:`ObserverDesign.law`).

Design
------
- :func:`design_kalman`: the steady-state Kalman filter from the discrete algebraic
  Riccati equation (``scipy.linalg.solve_discrete_are``, the dual of the LQR problem,
  as python-control's ``dlqe``):
  :math:`P = A_o P A_o^T - A_o P C_o^T (C_o P C_o^T + V)^{-1} C_o P A_o^T + W`,
  :math:`L = P C_o^T (C_o P C_o^T + V)^{-1}`.
- :func:`design_observer`: pole placement (``scipy.signal.place_poles`` on the dual pair
  :math:`(A_o^T, (C_o A_o)^T)`, which places the eigenvalues of
  :math:`A_o - A_o L C_o`).

Defaults (:data:`DEFAULT_PROCESS_NOISE`, :data:`PRESSURE_FULL_SCALE`,
:data:`SENSOR_ACCURACY`) are chosen for robustness and listed in
:mod:`pavedesign.defaults`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg
import scipy.signal

from .checks import (
    MeasurementGuard,
    check_covariance,
    check_measured_signals,
    check_observer_poles,
    first_value,
)
from .dmpc.design import DMPCDesign
from .errors import DesignError, SettingsError
from .lti import StateSpace, feedback

if TYPE_CHECKING:  # pragma: no cover
    from .plant import Plant

__all__ = [
    "DEFAULT_MEASURED",
    "DISPLACEMENT_ACCURACY",
    "DEFAULT_PROCESS_NOISE",
    "PRESSURE_FULL_SCALE",
    "SENSOR_ACCURACY",
    "KalmanDesign",
    "ObserverDesign",
    "ObserverState",
    "default_sensor_noise",
    "design_kalman",
    "design_observer",
    "measurement_model",
    "observer_law",
]

#: Signals the default output-feedback DMPC measures: the load only (a pressure
#: transducer, read as the total load in tonne-force).
DEFAULT_MEASURED: tuple[str, ...] = ("load_t",)

#: Variance (V^2) of the white process noise that enters the augmented model through
#: the input channel, :math:`W = q\\, B_o B_o^T`, a random increment of the valve
#: voltage per sample.  Chosen for robustness, not for the fastest estimate: the plant's
#: lightly damped modes (zeta = 0.0037 and 0.0145) make a fast filter fragile.  Issue 15's
#: prototype at dt = 0.1 s: q = 1e-2 left about 1 in 5 of the +-10 % Monte Carlo plants
#: unstable, q = 1e-4 kept 40 of 40 stable.  ``benchmarks/observer_monte_carlo.py``
#: measures the margin over 100 plants (worst spectral radius).
DEFAULT_PROCESS_NOISE = 1e-4

#: Full scale of the default pressure transducer (Pa): 40 MPa.
PRESSURE_FULL_SCALE = 40e6

#: Accuracy of the default transducer as a fraction of its full scale (0.1 %), read as
#: the standard deviation of white measurement noise: 40 kPa on the pressure, i.e.
#: :math:`n A_2 \\cdot 40\\,kPa / (1000 g)` = 0.0127 t on the load of the paper's plant
#: (two cylinders of A_2 = 1.56e-3 m^2).
SENSOR_ACCURACY = 1e-3

#: Standard deviation of the displacement sensors as a fraction of the displacement the
#: plant reaches at full valve voltage (an LVDT of 0.1 % accuracy over that range).
DISPLACEMENT_ACCURACY = 1e-3

#: Outputs that are a fixed multiple of the pressure (their sensor is the transducer).
_PRESSURE_LIKE = ("pressure", "force", "load_kN", "load_t")


def default_sensor_noise(plant: Plant, measured: Sequence[str] = DEFAULT_MEASURED) -> np.ndarray:
    """Standard deviation of each measured signal's sensor noise, in its own unit.

    Pressure, force and load come from one pressure transducer of
    :data:`SENSOR_ACCURACY` x :data:`PRESSURE_FULL_SCALE` (0.1 % of 40 MPa = 40 kPa),
    converted through the plant's output map (the piston area: load in t =
    :math:`n A_2 p / (1000 g)`).  The piston stroke and the spool position have
    :data:`DISPLACEMENT_ACCURACY` of the value the plant reaches at full valve voltage.

    Parameters
    ----------
    plant
        The plant whose output maps convert the pressure noise.
    measured
        Names of the measured signals (:meth:`pavedesign.plant.Plant.output_names`).

    Returns
    -------
    numpy.ndarray
        ``(n_s,)`` standard deviations.
    """
    names = check_measured_signals(measured, plant.output_names())
    sigma_p = SENSOR_ACCURACY * PRESSURE_FULL_SCALE
    x_full = plant.steady_state(plant.valve_range[1])
    out = []
    for name in names:
        c = plant.linearize(name).C[0]
        if name in _PRESSURE_LIKE:
            out.append(abs(c[-1]) * sigma_p)  # the output is c_p * p
        else:
            out.append(DISPLACEMENT_ACCURACY * abs(float(c @ x_full)))
    return np.array(out)


def measurement_model(
    plant: Plant, design: DMPCDesign, measured: Sequence[str]
) -> tuple[tuple[str, ...], tuple[str, ...], np.ndarray, np.ndarray]:
    """The measured signals' names, units, matrix :math:`C_s` and the map ``M``.

    Parameters
    ----------
    plant
        The plant the design was computed for.
    design
        The DMPC design (its ``output_name`` is the controlled output).
    measured
        Names of the measured signals.

    Returns
    -------
    names, units, Cs, M
        ``Cs`` ``(n_s, n)`` from :meth:`pavedesign.plant.Plant.linearize`; ``M``
        ``(n_y, n_s)`` with :math:`C_m = M C_s` (the controlled output from the measured
        signals).

    Raises
    ------
    DesignError
        For an unknown signal, or a controlled output that is not a combination of the
        measured signals.
    """
    names = check_measured_signals(measured, plant.output_names())
    sys = plant.linearize(names)
    Cs = np.array(sys.C)
    if Cs.shape[1] != design.n_x:
        raise DesignError(
            f"plant has {Cs.shape[1]} states, the design {design.n_x}; design the observer "
            "on the plant the DMPC was designed for"
        )
    M = np.linalg.lstsq(Cs.T, np.asarray(design.Cd).T, rcond=None)[0].T
    resid = np.abs(M @ Cs - design.Cd).max()
    if not resid <= 1e-9 * max(np.abs(design.Cd).max(), 1e-300):
        raise DesignError(
            f"measured = {names!r} does not determine the controlled output "
            f"{design.output_name!r}: no loop on it can be offset-free; add "
            f"{design.output_name!r} (or 'pressure') to measured"
        )
    return names, tuple(sys.output_units), Cs, M


def _augmented(design: DMPCDesign, Cs: np.ndarray) -> tuple[np.ndarray, ...]:
    """Wang's augmented model of :math:`(A_m, B_m, C_s)`: ``(A_o, B_o, C_o)``."""
    A, B = np.asarray(design.Ad), np.asarray(design.Bd)
    n, ns = A.shape[0], Cs.shape[0]
    Ao = np.zeros((n + ns, n + ns))
    Ao[:n, :n] = A
    Ao[n:, :n] = Cs @ A
    Ao[n:, n:] = np.eye(ns)
    Bo = np.vstack([B, Cs @ B])
    Co = np.hstack([np.zeros((ns, n)), np.eye(ns)])
    return Ao, Bo, Co


def _readonly(a: np.ndarray) -> np.ndarray:
    arr = np.array(a, dtype=float if not np.iscomplexobj(a) else complex)
    arr.setflags(write=False)
    return arr


def observer_law(
    Kx: np.ndarray,
    Ky: np.ndarray,
    Ao: np.ndarray,
    Bo: np.ndarray,
    Co: np.ndarray,
    L: np.ndarray,
    M: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Matrices of the observer-based DMPC law (Eq. 39 on the estimate) in measurement form.

    State :math:`\\zeta = [\\bar\\chi (n_o);\\ u(k-1) (m)]`, input
    :math:`w = [z (n_s);\\ r (q);\\ u_a (m)]`, output :math:`u(k)`; with
    :math:`K_o = [K_x,\\ K_y M]` (the DMPC gain on the observer's state) and
    :math:`F = I - L C_o`:

    .. math::
        u &= -K_o F \\bar\\chi + u(k-1) - K_o L z + K_y r, \\\\
        \\bar\\chi^+ &= A_o F \\bar\\chi - B_o u(k-1) + A_o L z + B_o u_a, \\qquad
        u(k-1)^+ = u_a.

    ``L = 0`` gives the prediction-only law of a sample whose measurement is missing.

    Returns
    -------
    (A, B, C, D)
        ``(n_o + m, n_o + m)``, ``(n_o + m, n_s + q + m)``, ``(m, n_o + m)``,
        ``(m, n_s + q + m)``.
    """
    Kx, Ky = np.atleast_2d(Kx), np.atleast_2d(Ky)
    m, q = Kx.shape[0], Ky.shape[1]
    no, ns = Ao.shape[0], Co.shape[0]
    Ko = np.hstack([Kx, Ky @ M])
    F = np.eye(no) - L @ Co
    nz, nw = no + m, ns + q + m
    A = np.zeros((nz, nz))
    A[:no, :no] = Ao @ F
    A[:no, no:] = -Bo
    B = np.zeros((nz, nw))
    B[:no, :ns] = Ao @ L
    B[:no, ns + q :] = Bo
    B[no:, ns + q :] = np.eye(m)
    C = np.zeros((m, nz))
    C[:, :no] = -Ko @ F
    C[:, no:] = np.eye(m)
    D = np.zeros((m, nw))
    D[:, :ns] = -Ko @ L
    D[:, ns : ns + q] = Ky
    return A, B, C, D


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """A frozen observer for a DMPC design (see the module's conventions).

    Attributes
    ----------
    design
        The :class:`~pavedesign.dmpc.DMPCDesign` the observer serves.
    measured, units
        Names of the measured signals (the order of ``step``'s array) and their units.
    Cs
        ``(n_s, n)``: :math:`z = C_s x_m` in plant coordinates.
    M
        ``(n_y, n_s)``: the controlled output :math:`y = M z`.
    A, B, C
        The observer's augmented model :math:`(A_o, B_o, C_o)`, state
        :math:`[\\Delta x_m; z]`.
    L
        ``(n_o, n_s)`` gain in filter form:
        :math:`\\hat\\chi(k|k) = \\bar\\chi + L (z - C_o \\bar\\chi)`.
    eigenvalues
        The observer's: :math:`\\lambda(A_o - A_o L C_o)`.
    closed_loop_eigenvalues
        Those of :meth:`closed_loop` (plant, controller and observer together, on the
        design's plant): the controller's :math:`\\lambda(A_e - B_e K)` and the observer's
        (the separation principle).
    method
        ``"kalman"`` or ``"poles"``.
    """

    design: DMPCDesign = field(repr=False)
    measured: tuple[str, ...]
    units: tuple[str, ...]
    Cs: np.ndarray
    M: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    L: np.ndarray
    eigenvalues: np.ndarray
    closed_loop_eigenvalues: np.ndarray
    method: str

    @property
    def n_s(self) -> int:
        """Number of measured signals."""
        return len(self.measured)

    @property
    def n_o(self) -> int:
        """Number of observer states ``n + n_s``."""
        return self.A.shape[0]

    @property
    def predictor_gain(self) -> np.ndarray:
        """:math:`A_o L`, the gain of the equivalent one-step predictor
        :math:`\\bar\\chi^+ = A_o \\bar\\chi + B_o \\Delta u + A_o L (z - C_o \\bar\\chi)`."""
        return self.A @ self.L

    @property
    def spectral_radius(self) -> float:
        """:math:`\\max |\\lambda(A_o - A_o L C_o)|`."""
        return float(np.max(np.abs(self.eigenvalues)))

    def runtime(self) -> ObserverState:
        """A fresh run-time :class:`ObserverState` (prediction, correction)."""
        return ObserverState(self)

    def initial_signals(self, measurement: object) -> np.ndarray:
        """The measured signals at a controller's reset, ``(n_s,)``.

        ``measurement`` is the signals themselves (a float or an array in the order of
        :attr:`measured`), or a :class:`pavedesign.loop.Measurement`: its ``signals``
        when set, else its ``y`` for load-only feedback, else :math:`C_s x`.  ``None``
        gives zeros (the first correction then sees the whole measurement).

        Raises
        ------
        SettingsError
            When ``measurement`` is none of these (a controller's reset raises it).
        """
        if measurement is None:
            return np.zeros(self.n_s)
        try:
            if hasattr(measurement, "x"):
                sig = getattr(measurement, "signals", None)
                if sig is not None:
                    return np.asarray(sig, dtype=float).reshape(self.n_s)
                if self.measured == (self.design.output_name,):
                    return np.array([float(measurement.y)])  # type: ignore[attr-defined]
                return self.Cs @ np.asarray(measurement.x, dtype=float)
            return np.asarray(measurement, dtype=float).reshape(self.n_s)
        except (TypeError, ValueError) as e:
            raise SettingsError(
                f"measurement = {measurement!r}: give the {self.n_s} measured signals "
                f"{self.measured!r} at the start (or a Measurement)"
            ) from e

    def law(self, *, correct: bool = True) -> StateSpace:
        """The observer-based DMPC law in measurement form (:func:`observer_law`).

        Parameters
        ----------
        correct
            ``False``: the prediction-only law (``L = 0``) of a missing measurement.

        Returns
        -------
        StateSpace
            State ``[chi_bar (n_o); u_prev (m)]``, input ``[z (n_s); r (q); u_applied
            (m)]``, output ``u``, ``dt`` of the design.
        """
        d = self.design
        L = self.L if correct else np.zeros_like(self.L)
        A, B, C, D = observer_law(d.Kx, d.Ky, self.A, self.B, self.C, L, self.M)
        n, m, q = d.n_x, d.n_u, d.n_y
        names = tuple(f"dx_hat[{i}]" for i in range(n)) + tuple(
            f"z_hat[{s}]" for s in self.measured
        )
        return StateSpace(
            A,
            B,
            np.zeros((A.shape[0], 0)),
            C,
            D,
            1.0 if d.dt is None else d.dt,
            names + tuple(f"u_prev[{i}]" for i in range(m)),
            tuple(self.measured)
            + tuple(f"r[{i}]" for i in range(q))
            + tuple(f"u_applied[{i}]" for i in range(m)),
            (),
            tuple(f"u[{i}]" for i in range(m)),
        )

    def plant_model(self, plant_model: StateSpace | None = None) -> StateSpace:
        """The discrete plant with the measured signals as outputs: ``C = C_s``.

        Parameters
        ----------
        plant_model
            A discrete plant (``dt`` of the design) to use instead of the design's
            :math:`(A_m, B_m)`, e.g. a Monte Carlo plant; its ``C`` is replaced by the
            measured rows only when it has one output per measured signal.
        """
        d = self.design
        if plant_model is None:
            dt = 1.0 if d.dt is None else d.dt
            E = np.zeros((d.n_x, 0))
            return StateSpace(d.Ad, d.Bd, E, self.Cs, np.zeros((self.n_s, 1)), dt)
        return plant_model

    def closed_loop(self, plant_model: StateSpace | None = None) -> StateSpace:
        """The loop of the plant, the DMPC and this observer: :func:`pavedesign.lti.feedback`.

        Parameters
        ----------
        plant_model
            The discrete plant with the *measured signals* as outputs
            (``C`` ``(n_s, n)``); default the design's plant with :attr:`Cs`.  Give a
            Monte Carlo plant's model to judge robust stability.

        Returns
        -------
        StateSpace
            State :math:`[x_m; \\bar\\chi; u(k-1)]`, input ``r`` (``n_y``), outputs
            ``[z; u]``.
        """
        return feedback(self.plant_model(plant_model), self.law(), n_ref=self.design.n_y)

    def review(self, plants: Sequence[Plant]) -> dict[str, float]:
        """Robust-stability margin of the observer-based loop over ``plants``.

        Each plant's linearisation is discretised (exact ZOH) at the design's ``dt``
        with the measured signals as outputs and closed with this law
        (:meth:`closed_loop`).

        Returns
        -------
        dict
            ``worst_spectral_radius`` (the largest over the plants), ``margin``
            (``1 - worst``; negative: some plant is unstable), ``n_unstable``,
            ``n_plants``, ``nominal_spectral_radius``.
        """
        rho = [
            float(np.max(np.abs(self.closed_loop(_measured_model(p, self)).poles))) for p in plants
        ]
        worst = max(rho) if rho else math.nan
        return {
            "worst_spectral_radius": worst,
            "margin": 1.0 - worst,
            "n_unstable": float(sum(r >= 1.0 for r in rho)),
            "n_plants": float(len(rho)),
            "nominal_spectral_radius": float(np.max(np.abs(self.closed_loop_eigenvalues))),
        }


def _measured_model(plant: Plant, obs: ObserverDesign) -> StateSpace:
    """``plant``'s exact ZOH model at the design's ``dt`` with the measured outputs."""
    dt = 1.0 if obs.design.dt is None else obs.design.dt
    return plant.linearize(obs.measured).discretize(dt, warn=False)


@dataclass(frozen=True, eq=False)
class KalmanDesign(ObserverDesign):
    """A steady-state Kalman filter for a DMPC design (:func:`design_kalman`).

    Attributes
    ----------
    process_noise
        The setting: the input-channel variance ``q`` (V^2), or ``None`` when a full
        matrix was given.
    measurement_noise
        Standard deviation of each measured signal's noise (its unit).
    W, V
        Process and measurement noise covariances of the Riccati equation.
    P
        The stabilising solution (a-priori error covariance :math:`\\hat\\chi(k|k-1)`).
    """

    process_noise: float | None = None
    measurement_noise: tuple[float, ...] = ()
    W: np.ndarray | None = field(default=None, repr=False)
    V: np.ndarray | None = field(default=None, repr=False)
    P: np.ndarray | None = field(default=None, repr=False)


def _finish(
    design: DMPCDesign,
    names: tuple[str, ...],
    units: tuple[str, ...],
    Cs: np.ndarray,
    M: np.ndarray,
    Ao: np.ndarray,
    Bo: np.ndarray,
    Co: np.ndarray,
    L: np.ndarray,
    cls: type[ObserverDesign],
    **extra: object,
) -> ObserverDesign:
    """Eigenvalues, the closed loop's eigenvalues and the frozen result."""
    eig = np.linalg.eigvals(Ao - Ao @ L @ Co)
    if not np.all(np.isfinite(L)) or not np.all(np.isfinite(eig)):
        raise DesignError("the observer gain is not finite; check the noise settings")
    if np.max(np.abs(eig)) >= 1.0:
        raise DesignError(
            f"observer eigenvalues up to |lambda| = {np.max(np.abs(eig)):.6g} >= 1: the pair "
            f"(A_o, C_o) with measured = {names!r} is not detectable for this design; "
            "measure the load ('load_t') or increase the process noise"
        )
    obs = cls(
        design=design,
        measured=names,
        units=units,
        Cs=_readonly(Cs),
        M=_readonly(M),
        A=_readonly(Ao),
        B=_readonly(Bo),
        C=_readonly(Co),
        L=_readonly(L),
        eigenvalues=_readonly(eig),
        closed_loop_eigenvalues=_readonly(np.zeros(0)),
        method="kalman" if cls is KalmanDesign else "poles",
        **extra,
    )
    cl_eig = np.linalg.eigvals(obs.closed_loop().A)
    return dataclasses.replace(obs, closed_loop_eigenvalues=_readonly(cl_eig))


def _check_design(design: object) -> DMPCDesign:
    if not isinstance(design, DMPCDesign):
        raise DesignError(
            f"design = {design!r} must be a DMPCDesign (pavedesign.dmpc.design_for_plant)"
        )
    if design.n_u != 1 or design.n_y != 1:
        raise DesignError(
            f"the observer serves a single-input single-output DMPC; this design has "
            f"{design.n_u} inputs and {design.n_y} outputs"
        )
    return design


def _detectable(Ao: np.ndarray, Co: np.ndarray, names: tuple[str, ...]) -> None:
    """PBH test: raise unless every mode with |lambda| >= 1 is observable from ``Co``."""
    # the states differ by ten orders of magnitude (m and Pa): balance first
    _, (s, _perm) = scipy.linalg.matrix_balance(Ao, permute=False, separate=True)
    Ab = Ao * s[None, :] / s[:, None]
    Cb = Co * s[None, :]
    Cb = Cb / max(float(np.abs(Cb).max()), 1e-300) * max(float(np.abs(Ab).max()), 1.0)
    lam = np.linalg.eigvals(Ab)
    n = Ao.shape[0]
    for ev in lam[np.abs(lam) >= 1.0 - 1e-12]:
        H = np.vstack([ev * np.eye(n) - Ab, Cb])
        if np.linalg.matrix_rank(H, tol=1e-9 * max(1.0, np.abs(H).max())) < n:
            raise DesignError(
                f"measured = {names!r}: the pair (A_o, C_o) is not detectable (mode "
                f"lambda = {ev:.6g} is not seen by the measured signals); measure the load "
                "('load_t')"
            )


def design_kalman(
    plant: Plant,
    design: DMPCDesign,
    *,
    measured: Sequence[str] = DEFAULT_MEASURED,
    process_noise: float | np.ndarray | None = None,
    measurement_noise: float | Sequence[float] | None = None,
) -> KalmanDesign:
    """Steady-state Kalman filter on the DMPC's augmented model (Wang 2009, Section 1.6).

    Parameters
    ----------
    plant
        The plant the DMPC was designed for (:func:`pavedesign.plant.load_model`); its
        outputs name the measured signals.
    design
        The DMPC design (:func:`pavedesign.dmpc.design_for_plant`), one input, one
        controlled output.
    measured
        Names of the measured signals, from :meth:`pavedesign.plant.Plant.output_names`:
        ``"load_t"`` (t), ``"pressure"`` (Pa), ``"piston_stroke"`` (m),
        ``"spool_position"`` (m) ...; they must determine the controlled output.
    process_noise
        Variance ``q`` (V^2) of white noise entering through the input channel,
        :math:`W = q B_o B_o^T` (default :data:`DEFAULT_PROCESS_NOISE`, chosen for
        robustness), or the full ``(n_o, n_o)`` covariance :math:`W` (symmetric,
        positive semi-definite).  With more than one measured signal a scalar ``q`` also
        puts :math:`q\\,\\sigma_i^2/\\sigma_1^2` on each extra output state (the extra
        integrators are otherwise not excited and the filter would not converge there).
    measurement_noise
        Standard deviation of each measured signal's noise in its unit (one float or
        one per signal); default :func:`default_sensor_noise` (a 0.1 % pressure
        transducer of 40 MPa full scale: 0.0127 t on the load).  :math:`V =
        \\mathrm{diag}(\\sigma^2)`.

    Returns
    -------
    KalmanDesign

    Raises
    ------
    DesignError
        For an unknown signal, a covariance that is not positive (semi-)definite,
        a pair :math:`(A_o, C_o)` that is not detectable, or a Riccati equation without a
        stabilising solution.

    Notes
    -----
    .. math::
        P = A_o P A_o^T - A_o P C_o^T (C_o P C_o^T + V)^{-1} C_o P A_o^T + W, \\qquad
        L = P C_o^T (C_o P C_o^T + V)^{-1},

    solved by ``scipy.linalg.solve_discrete_are(A_o.T, C_o.T, W, V)``.
    """
    design = _check_design(design)
    names, units, Cs, M = measurement_model(plant, design, measured)
    Ao, Bo, Co = _augmented(design, Cs)
    no, ns = Ao.shape[0], Co.shape[0]
    _detectable(Ao, Co, names)
    if measurement_noise is None:
        sigma = default_sensor_noise(plant, names)
    else:
        sigma = np.atleast_1d(np.asarray(measurement_noise, dtype=float)).ravel()
        if sigma.size == 1 and ns > 1:
            sigma = np.full(ns, sigma[0])
        if sigma.size != ns:
            raise DesignError(
                f"measurement_noise has {sigma.size} entries; give one standard deviation "
                f"per measured signal {names!r}"
            )
    V = check_covariance("measurement_noise", np.diag(sigma**2), ns, definite=True)
    q_set: float | None
    if process_noise is None or np.ndim(process_noise) == 0:
        q_set = DEFAULT_PROCESS_NOISE if process_noise is None else float(process_noise)
        if not (math.isfinite(q_set) and q_set > 0):
            raise DesignError(
                f"process_noise = {process_noise!r} must be a positive variance (V^2) or an "
                f"({no}, {no}) covariance; e.g. {DEFAULT_PROCESS_NOISE:g}"
            )
        W = q_set * (Bo @ Bo.T)
        for i in range(1, ns):
            W[Ao.shape[0] - ns + i, Ao.shape[0] - ns + i] += q_set * sigma[i] ** 2 / sigma[0] ** 2
    else:
        q_set = None
        W = np.asarray(process_noise, dtype=float)
    W = check_covariance("process_noise", W, no, definite=False)
    try:
        P = scipy.linalg.solve_discrete_are(Ao.T, Co.T, W, V)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise DesignError(
            f"the Kalman filter's Riccati equation has no stabilising solution for "
            f"measured = {names!r}, process_noise = {process_noise!r} ({e}); the noise "
            "must excite every mode on the unit circle: use the input-channel variance"
        ) from e
    L = P @ Co.T @ np.linalg.inv(Co @ P @ Co.T + V)
    return _finish(  # type: ignore[return-value]
        design, names, units, Cs, M, Ao, Bo, Co, L, KalmanDesign,
        process_noise=q_set, measurement_noise=tuple(float(s) for s in sigma),
        W=_readonly(W), V=_readonly(V), P=_readonly(P),
    )  # fmt: skip


def design_observer(
    plant: Plant,
    design: DMPCDesign,
    *,
    measured: Sequence[str] = DEFAULT_MEASURED,
    poles: Sequence[complex] | np.ndarray,
) -> ObserverDesign:
    """Observer by pole placement on the DMPC's augmented model (filter form).

    Parameters
    ----------
    plant, design, measured
        As for :func:`design_kalman`.
    poles
        The ``n_o = n + n_s`` eigenvalues of :math:`A_o - A_o L C_o` (inside the unit
        disc; complex ones in conjugate pairs; a value repeated at most ``n_s`` times).

    Returns
    -------
    ObserverDesign

    Raises
    ------
    DesignError
        For an unknown signal, poles outside the unit disc or of the wrong number, a
        pair that is not detectable, or poles ``scipy.signal.place_poles`` cannot place.

    Notes
    -----
    ``place_poles(A_o^T, (C_o A_o)^T, poles)`` (on the diagonally balanced pair, then
    scaled back) returns :math:`G` with :math:`\\lambda(A_o^T - A_o^T C_o^T G) = `
    ``poles``; the filter gain is :math:`L = G^T`, so that :math:`A_o - A_o L C_o` has
    the requested eigenvalues (checked to 1e-6, else :class:`DesignError`).
    """
    design = _check_design(design)
    names, units, Cs, M = measurement_model(plant, design, measured)
    Ao, Bo, Co = _augmented(design, Cs)
    no = Ao.shape[0]
    p = check_observer_poles(poles, no)
    _detectable(Ao, Co, names)
    # balance first (the states span ten orders of magnitude): chi = S xi
    _, (sc, _perm) = scipy.linalg.matrix_balance(Ao, permute=False, separate=True)
    Ab = Ao * sc[None, :] / sc[:, None]
    Cb = Co * sc[None, :]
    try:
        res = scipy.signal.place_poles(Ab.T, (Cb @ Ab).T, p)
    except ValueError as e:
        raise DesignError(f"poles = {list(p)!r} cannot be placed: {e}") from e
    L = sc[:, None] * np.asarray(res.gain_matrix).T  # L = S L_xi
    got = np.linalg.eigvals(Ao - Ao @ L @ Co)
    worst = max(float(np.min(np.abs(got - pk))) for pk in p)
    if not worst <= 1e-6:
        raise DesignError(
            f"poles = {list(p)!r} were placed only to {worst:.3g} (achieved "
            f"{np.round(got, 6).tolist()}); choose poles nearer the open-loop ones"
        )
    return _finish(design, names, units, Cs, M, Ao, Bo, Co, L, ObserverDesign)


class ObserverState:
    """The run-time state of an observer: :math:`\\bar\\chi(k) = \\hat\\chi(k|k-1)`.

    Built by :meth:`ObserverDesign.runtime`; the one observer run-time of both DMPC
    controllers.  Nothing raises in :meth:`signals`, :meth:`correct` and :meth:`predict`.

    Attributes
    ----------
    design
        The :class:`ObserverDesign`.
    chi_bar
        The prediction :math:`\\bar\\chi` ``(n_o,)``.
    chi_hat
        The last corrected estimate :math:`\\hat\\chi(k|k)` ``(n_o,)``.
    skipped
        Corrections skipped since the reset (NaN or implausible measurement).
    """

    def __init__(self, obs: ObserverDesign) -> None:
        self.design = obs
        d = obs.design
        out = d.output_name
        #: index of the controlled output among the measured signals (None: not measured)
        self._i_guard = obs.measured.index(out) if out in obs.measured else None
        self.reset(np.zeros(obs.n_s))

    def reset(self, z0: np.ndarray) -> None:
        """Start at rest: :math:`\\bar\\chi = [0; z_0]`; ``skipped = 0``."""
        obs = self.design
        z = np.asarray(z0, dtype=float).reshape(obs.n_s)
        self.chi_bar = np.concatenate(
            [np.zeros(obs.n_o - obs.n_s), np.where(np.isfinite(z), z, 0.0)]
        )
        self.chi_hat = self.chi_bar.copy()
        self.skipped = 0

    def signals(
        self, y_meas: float | np.ndarray, r: float | np.ndarray, guard: MeasurementGuard
    ) -> tuple[float, np.ndarray]:
        """``(r, z)``: the reference through ``guard.reference`` and the measured signals
        ``(n_s,)``, the controlled output through ``guard.measurement`` (NaN when
        implausible); NaN for input that cannot be read."""
        ns = self.design.n_s
        try:
            rf = guard.reference(first_value(r))
            z = np.array(y_meas, dtype=float).reshape(ns)
            if self._i_guard is not None:
                z[self._i_guard] = guard.measurement(float(z[self._i_guard]))
        except (TypeError, ValueError, IndexError):
            return math.nan, np.full(ns, math.nan)
        return rf, z

    def correct(self, z: np.ndarray | float) -> bool:
        """:math:`\\hat\\chi = \\bar\\chi + L (z - C_o \\bar\\chi)`; a non-finite ``z`` skips
        it (:math:`\\hat\\chi = \\bar\\chi`, counted).  Returns whether it corrected.
        ``z`` is ``(n_s,)``, or a float for one signal."""
        obs = self.design
        z = np.asarray(z, dtype=float).reshape(obs.n_s)
        if not np.isfinite(z).all():
            self.chi_hat = self.chi_bar.copy()
            self.skipped += 1
            return False
        n = obs.n_o - obs.n_s  # C_o picks the signals out of [dx_m; z]
        self.chi_hat = self.chi_bar + obs.L @ (z - self.chi_bar[n:])
        return True

    def predict(self, du: float | np.ndarray) -> None:
        """:math:`\\bar\\chi^+ = A_o \\hat\\chi + B_o \\Delta u_a` (the applied increment)."""
        obs = self.design
        self.chi_bar = obs.A @ self.chi_hat + obs.B @ np.atleast_1d(du)

    @property
    def y_hat(self) -> np.ndarray:
        """The estimated controlled output :math:`\\hat y = M \\hat z` ``(n_y,)``."""
        obs = self.design
        return obs.M @ self.chi_hat[obs.n_o - obs.n_s :]

    def telemetry(self) -> dict[str, float]:
        """``skipped_corrections``, ``y_hat``, ``dx_hat[i]``, ``z_hat[<signal>]``."""
        obs = self.design
        n = obs.n_o - obs.n_s
        chi = self.chi_hat
        tele = {"skipped_corrections": float(self.skipped), "y_hat": float(self.y_hat[0])}
        tele |= {f"dx_hat[{i}]": float(chi[i]) for i in range(n)}
        tele |= {f"z_hat[{name}]": float(chi[n + j]) for j, name in enumerate(obs.measured)}
        return tele
