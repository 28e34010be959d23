r"""The default controllers: the one place reproduce, codegen, tuning, the notebooks and the
benchmarks take them from.

=====================  =====================================================================
name                   controller (:func:`default_controller`)
=====================  =====================================================================
``pid``                :class:`~pavedesign.pid.PID` with the MIGO gains
                       :data:`~pavedesign.pid.DEFAULT_GAINS` at
                       :data:`~pavedesign.pid.DEFAULT_DT` = 0.01 s
``mrac``               :class:`~pavedesign.mrac.MRAC` (Eq. 9-23), reference model of
                       Table II (t_s = 20 s, rho = 1), rates
                       :data:`~pavedesign.mrac.DEFAULT_GAMMA`, dt = 0.1 s
``dmpc``               :class:`~pavedesign.dmpc.DMPCController` on
                       :func:`~pavedesign.dmpc.design_for_plant` (Table II: a = 0.5,
                       N = 5, Np = 120; dt = 0.1 s, r_w = 1), unclamped (the paper's law)
``dmpc_constrained``   :class:`~pavedesign.dmpc.ConstrainedDMPC` on the same design, the
                       plant's valve range in the QP, window 10 samples
``dmpc_observer``      :class:`~pavedesign.dmpc.DMPCController` on the same design with
                       the steady-state Kalman filter of
                       :func:`~pavedesign.estimation.design_kalman`: it
                       measures the load only, clamps to the valve range
=====================  =====================================================================

The observer of ``dmpc_observer`` (the numbers live in :mod:`pavedesign.estimation`,
which :func:`default_parameters` reads, as for the other controllers):

``measured = ("load_t",)`` (:data:`~pavedesign.estimation.DEFAULT_MEASURED`)
    What a load-application machine measures: the load, through a pressure transducer.
``measurement_noise``: 0.0127 t (:func:`~pavedesign.estimation.default_sensor_noise`)
    A pressure transducer of 0.1 % (:data:`~pavedesign.estimation.SENSOR_ACCURACY`) of
    a 40 MPa full scale (:data:`~pavedesign.estimation.PRESSURE_FULL_SCALE`): 40 kPa,
    converted to the load through the piston area, :math:`n A_2 \cdot 40\,kPa /
    (1000 g)` with :math:`n A_2` = 3.12e-3 m^2.
``process_noise = 1e-4`` V^2 (:data:`~pavedesign.estimation.DEFAULT_PROCESS_NOISE`)
    Chosen for robustness, not speed: the variance of a random valve-voltage increment
    per sample.  The plant's lightly damped modes (zeta = 0.0037 and 0.0145) make a fast
    filter fragile: over the 100 seeded +-10 % Table I plants of
    :func:`~pavedesign.scenarios.perturbed_plants` (seed 0) q = 1e-2 leaves 30 loops
    unstable, 1e-3 leaves 4, 1e-4 none (worst spectral radius 0.9952;
    ``benchmarks/observer_monte_carlo.py``).

Every controller gets the plant's valve range (``plant.valve_range``, 0-24 V for the
paper's valve) and its signal limits (``plant.signal_limits()``): a load
outside the sensor's plausible range of the model file is a bad sample, and the
reference is clipped to the loads reachable at the valve limits.  The numbers
themselves stay with the modules that define them (the
signature of :func:`~pavedesign.dmpc.design_for_plant`, :class:`~pavedesign.mrac.MRAC`,
:data:`~pavedesign.pid.DEFAULT_GAINS`); :func:`default_parameters` reads them from there,
under the names of the tuning search spaces (:mod:`pavedesign.tuning.spaces`), and
:func:`default_controller` builds every controller from those parameters, so a tuning
evaluator given :func:`default_parameters` builds the same controller.

The deliberate departures from these defaults, each stated here and nowhere else:

``clamp=True`` (``dmpc`` only)
    The law clips its own output to the valve range, so its ``u(k-1)`` is the applied
    voltage.  ``pavedesign codegen --controller dmpc`` generates this law
    (:data:`CODEGEN_CLAMP`): on the target the C law must not wind up against the
    valve.  ``reproduce``, the tuning and the notebooks run the paper's law unclamped
    (the valve clips what reaches the plant).
``fast=True`` (``dmpc``, ``dmpc_constrained``)
    The aggressive design :data:`FAST_DMPC` (dt = 0.01 s, r_w = 1e-3, Table II
    otherwise) of the report's constraint study (``dmpc_fast*`` runs), notebook 03 and
    the constrained-DMPC benchmarks: the unconstrained law asks for 52 V and -19 V on
    the step, so the valve range matters.
``dt=...``
    Another sampling time; the DMPC is designed at it, the MRAC and the PID keep their
    rates and gains (the PID's were tuned at 0.01 s).
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from .errors import SettingsError

if TYPE_CHECKING:  # pragma: no cover
    from .plant import Plant

__all__ = [
    "CODEGEN_CLAMP",
    "CONTROLLERS",
    "FAST_DMPC",
    "default_controller",
    "default_design",
    "default_parameters",
]

#: Names :func:`default_controller` knows.
CONTROLLERS: tuple[str, ...] = ("pid", "mrac", "dmpc", "dmpc_constrained", "dmpc_observer")

#: The aggressive DMPC design (``fast=True``): only what departs from Table II.
FAST_DMPC: Mapping[str, float] = MappingProxyType({"dt": 0.01, "r_w": 1e-3})

#: ``clamp`` of the DMPC that ``pavedesign codegen --controller dmpc`` generates.
CODEGEN_CLAMP: bool = True


def _check_name(name: object) -> str:
    if not isinstance(name, str) or name not in CONTROLLERS:
        raise SettingsError(
            f"controller name = {name!r} is not known; choose one of {list(CONTROLLERS)}"
        )
    return name


def _signature_defaults(func: Any, names: tuple[str, ...]) -> dict[str, Any]:
    params = inspect.signature(func).parameters
    return {n: params[n].default for n in names}


def default_parameters(
    name: str, *, dt: float | None = None, fast: bool = False
) -> dict[str, float | int]:
    """Design parameters of a default controller, named as in the tuning search spaces.

    Parameters
    ----------
    name
        One of :data:`CONTROLLERS`.
    dt
        Sampling time (s) instead of the controller's default.
    fast
        The DMPC design :data:`FAST_DMPC` (``dmpc`` and ``dmpc_constrained`` only).

    Returns
    -------
    dict
        ``pid``: ``Kp, Ki, Kd, Tf, dt``; ``mrac``: ``gamma_1, gamma_2, gamma_0, t_s, rho,
        dt``; ``dmpc``: ``a, N, Np, r_w, dt`` (Table II, Eq. 26-39);
        ``dmpc_constrained``: those and ``window``; ``dmpc_observer``: those of ``dmpc``
        and ``process_noise`` (V^2, the Kalman filter's input-channel variance).

    Raises
    ------
    SettingsError
        For an unknown ``name``, or ``fast`` with a controller other than a DMPC.
    """
    name = _check_name(name)
    if fast and not name.startswith("dmpc"):
        raise SettingsError(
            f"fast = True selects the DMPC design FAST_DMPC; controller {name!r} has no such "
            "variant (use fast=False)"
        )
    params: dict[str, float | int]
    if name == "pid":
        from .pid import DEFAULT_DT, DEFAULT_GAINS

        g = DEFAULT_GAINS
        params = {"Kp": g.Kp, "Ki": g.Ki, "Kd": g.Kd, "Tf": g.Tf, "dt": DEFAULT_DT}
    elif name == "mrac":
        from .mrac import MRAC

        probe = MRAC()
        params = {
            "gamma_1": float(probe.Gamma[0]),
            "gamma_2": float(probe.Gamma[1]),
            "gamma_0": float(probe.Gamma[2]),
            "t_s": probe.reference.t_s,
            "rho": probe.reference.rho,
            "dt": probe.dt,
        }
    else:
        from .dmpc import ConstrainedDMPC, design_for_plant

        params = _signature_defaults(design_for_plant, ("a", "N", "Np", "r_w", "dt"))
        if fast:
            params.update(FAST_DMPC)
        if name == "dmpc_constrained":
            params.update(_signature_defaults(ConstrainedDMPC, ("window",)))
        if name == "dmpc_observer":
            from .estimation import DEFAULT_PROCESS_NOISE

            params["process_noise"] = DEFAULT_PROCESS_NOISE
    if dt is not None:
        params["dt"] = dt
    return params


def default_design(plant: Plant, *, dt: float | None = None, fast: bool = False) -> Any:
    """The DMPC design of ``dmpc`` and ``dmpc_constrained``: :func:`design_for_plant`
    with :func:`default_parameters` (Table II, or :data:`FAST_DMPC` with ``fast``).

    Returns
    -------
    DMPCDesign
    """
    from .dmpc import design_for_plant

    p = default_parameters("dmpc", dt=dt, fast=fast)
    return design_for_plant(
        plant,
        dt=float(p["dt"]),
        a=float(p["a"]),
        N=int(p["N"]),
        Np=int(p["Np"]),
        r_w=float(p["r_w"]),
    )


def default_controller(
    name: str,
    plant: Plant,
    *,
    dt: float | None = None,
    clamp: bool = False,
    fast: bool = False,
) -> Any:
    """The default controller ``name`` on ``plant`` (the table of :mod:`pavedesign.defaults`).

    Parameters
    ----------
    name
        ``"pid"``, ``"mrac"``, ``"dmpc"``, ``"dmpc_constrained"`` or ``"dmpc_observer"``.
    plant
        The plant of :func:`pavedesign.plant.load_model`; its ``valve_range`` is the
        controller's voltage range and the DMPC is designed on its linearisation.
    dt
        Sampling time (s) instead of the default (0.01 s for the PID, 0.1 s otherwise).
    clamp
        ``dmpc`` only: clip the law to the valve range (what codegen generates,
        :data:`CODEGEN_CLAMP`).
    fast
        The DMPCs only: the design :data:`FAST_DMPC`.

    Returns
    -------
    PID, MRAC, DMPCController or ConstrainedDMPC
        (``dmpc_observer``: a DMPCController with ``observer`` set)

    Raises
    ------
    SettingsError
        For an unknown ``name`` (the message lists the valid ones), or ``clamp`` /
        ``fast`` with a controller that has no such variant.
    """
    name = _check_name(name)
    if clamp and name != "dmpc":
        raise SettingsError(
            f"clamp = True applies to the unconstrained 'dmpc' only, not to {name!r} "
            "(the others never leave the valve range); use clamp=False"
        )
    p = default_parameters(name, dt=dt, fast=fast)
    lo, hi = (float(v) for v in plant.valve_range)
    limits = plant.signal_limits()
    if name == "pid":
        from .pid import PID, PIDGains

        gains = PIDGains(float(p["Kp"]), float(p["Ki"]), float(p["Kd"]), Tf=float(p["Tf"]))
        return PID(gains, float(p["dt"]), u_min=lo, u_max=hi, limits=limits)
    if name == "mrac":
        from .mrac import MRAC, reference_model

        return MRAC(
            reference_model(float(p["t_s"]), float(p["rho"])),
            dt=float(p["dt"]),
            gamma_1=float(p["gamma_1"]),
            gamma_2=float(p["gamma_2"]),
            gamma_0=float(p["gamma_0"]),
            u_min=lo,
            u_max=hi,
            limits=limits,
        )
    design = default_design(plant, dt=dt, fast=fast)
    if name == "dmpc_observer":
        from .dmpc import DMPCController
        from .estimation import design_kalman

        kd = design_kalman(plant, design, process_noise=float(p["process_noise"]))
        return DMPCController(design, observer=kd, limits=limits)
    if name == "dmpc":
        from .dmpc import DMPCController

        return DMPCController(design, clamp=clamp, limits=limits)
    from .dmpc import ConstrainedDMPC

    return ConstrainedDMPC(design, lo, hi, window=int(p["window"]), limits=limits)
