"""Reference values of the test suite: the numbers no test can derive on its own.

A number lives here when the number itself is what a test asserts (the docs or the report
quote it, or it pins the default model file or a default design) and no test can compute
it independently; wherever a test can (eigenvalues with numpy, the equilibrium of Eq. 6
solved by hand, an analytic formula), the test computes it and nothing is stored.

Every constant is a :class:`Reference`: the value, the tolerance a test compares with, what
the number is, where it comes from and why that tolerance.  All of them are regenerated,
through the public API only, by the one command (run from the repository root)::

    python tests/reference_values.py --regenerate

which prints each stored value beside the fresh one, flags those outside their tolerance,
and prints the fresh constants as Python source to paste below.  Regenerate after a
deliberate change of the model file, a default design, a metric's definition or a solver,
update the docs that quote the number, and say why in the commit.
``tests/test_reference_values.py`` fails when a stored constant and its regenerated value
disagree beyond the stated tolerance, so this module cannot rot silently.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Reference:
    """One stored reference number.

    Attributes
    ----------
    value
        The stored number (a float, or a tuple of complex numbers).
    rel, abs
        Relative and absolute tolerance of every comparison with it.
    what
        What the number is and which public call regenerates it.
    tolerance
        Why that tolerance.
    """

    value: float | tuple[complex, ...]
    rel: float
    abs: float
    what: str
    tolerance: str

    def approx(self) -> Any:
        """``pytest.approx`` of the value with the stated tolerances."""
        import pytest

        return pytest.approx(self.value, rel=self.rel, abs=self.abs)


# ----------------------------------------------------------------------- the plant (Eq. 6)
CORRECTED_PLANT_POLES = Reference(
    value=(
        -4535.761868758822 + 0j,
        -0.5989711094945744 - 41.306563363478546j,
        -0.5989711094945744 + 41.306563363478546j,
        -0.07332551638657214 - 19.713788719660243j,
        -0.07332551638657214 + 19.713788719660243j,
    ),
    rel=1e-9,
    abs=0.0,
    what=(
        "Poles (1/s) of the corrected default model, np.sort_complex(load_model()"
        ".linearize().poles); docs quote the 4536 1/s pole and the 19.7 / 41.3 rad/s modes."
    ),
    tolerance=(
        "LAPACK's eigenvalues of this 5x5 matrix agree to 1e-14 relative between "
        "algorithms (A vs A^T); 1e-9 leaves five orders for other BLAS builds and still "
        "catches a parameter change in its 9th digit."
    ),
)

STATIC_LOAD_24V_T = Reference(
    value=7.8686696441149,
    rel=1e-9,
    abs=0.0,
    what=(
        "Static total load (t) at full valve voltage, load_model().static_load(24.0): "
        "the top of the machine's load range (the audit prints it as 7.8687)."
    ),
    tolerance=(
        "One 5x5 linear solve of the equilibrium equations: rounding is ~1e-13 relative; "
        "1e-9 catches any change of the model file."
    ),
)

VOLTAGE_FOR_4T_V = Reference(
    value=12.22179387874003,
    rel=1e-9,
    abs=0.0,
    what=(
        "Valve voltage (V) whose static load is 4 t, load_model().voltage_for_load(4.0): "
        "the operating point of the paper's 0.5 t -> 4 t step (docs: 12.22 V)."
    ),
    tolerance="Two linear solves and an affine inverse: rounding ~1e-13 relative.",
)

PRINTED_PLANT_FASTEST_POLE = Reference(
    value=-4676060873.239435,
    rel=1e-9,
    abs=0.0,
    what=(
        "Fastest pole (1/s) of the model with Table I's values as printed, "
        "load_model(as_printed=True).linearize().poles.real.min(): a useless plant."
    ),
    tolerance=(
        "The dominant eigenvalue of a matrix whose largest entry it nearly equals: "
        "relative rounding ~1e-15; 1e-9 as for the corrected poles."
    ),
)

PRINTED_PLANT_FULL_VOLTAGE_FORCE_N = Reference(
    value=0.07409835818648426,
    rel=1e-9,
    abs=0.0,
    what=(
        "Total static force (N) at 24 V of the model as printed, "
        "load_model(as_printed=True).static_load(24.0, 'load_kN') * 1000: 0.07 N for a "
        "machine built for 80 kN."
    ),
    tolerance="One linear solve: rounding ~1e-12 relative even with the printed units.",
)

# ----------------------------------------------------------------------- open loop
OPEN_LOOP_SETTLING_TIME_S = Reference(
    value=42.39598455671373,
    rel=1e-6,
    abs=0.0,
    what=(
        "2 % settling time (s) of the open-loop step 0 V -> 12 V, "
        "open_loop_step(load_model()).settling_time_s (the paper quotes about 12 s; the "
        "lightly damped 19.7 rad/s mode rings longer).  It depends on the definition of "
        "pavedesign.metrics.settling_time: regenerate when that definition changes."
    ),
    tolerance=(
        "Band crossing interpolated on an exact ZOH simulation: rounding moves it by "
        "~1e-12 s; 1e-6 relative (42 us) catches a change of the sampling, the band or the "
        "interpolation."
    ),
)

# ----------------------------------------------------------------------- the DMPC designs
PAPER_DMPC_SPECTRAL_RADIUS = Reference(
    value=0.940042982126258,
    rel=1e-9,
    abs=0.0,
    what=(
        "Spectral radius of the closed loop of the paper's design (a = 0.5, N = 5, "
        "Np = 120, dt = 0.1 s, default r_w), design_for_plant(load_model())"
        ".spectral_radius; docs/dmpc.md quotes 0.940043."
    ),
    tolerance=(
        "Eigenvalues of a 6x6 closed loop after a well-conditioned (cond 119) solve: "
        "rounding ~1e-14; 1e-9 catches any change of the design defaults."
    ),
)

PAPER_DMPC_U_PEAK_V = Reference(
    value=12.227667791338483,
    rel=1e-9,
    abs=0.0,
    what=(
        "Peak valve voltage (V) of the paper's design on the step 0.5 t -> 4 t, "
        "design_checks(design_for_plant(load_model()), 0.5, 4.0).u_peak; docs/dmpc.md: 12.23 V."
    ),
    tolerance="A linear recursion of 1200 samples of a stable loop: rounding ~1e-13.",
)

PAPER_DMPC_OMEGA_CONDITION = Reference(
    value=119.1008020895553,
    rel=1e-9,
    abs=0.0,
    what=(
        "Condition number of the Hessian Omega (Eq. 35) of the paper's design, "
        "design_checks(design_for_plant(load_model())).omega_condition; docs/dmpc.md: 119.1."
    ),
    tolerance="eigvalsh of a symmetric 5x5 matrix: relative error ~cond * eps = 3e-14.",
)

FAST_DMPC_LINEAR_U_PEAK_V = Reference(
    value=52.15569142297364,
    rel=1e-9,
    abs=0.0,
    what=(
        "Peak voltage (V) the fast design (dt = 0.01 s, r_w = 1e-3) asks for on the "
        "linear plant without a valve, step 0.5 t -> 4 t, step_response(design_for_plant("
        "load_model(), dt=0.01, r_w=1e-3), 0.5, 4.0).u.max(); docs/dmpc.md: 52.2 V."
    ),
    tolerance="A linear recursion of a stable loop: rounding ~1e-13 relative.",
)

FAST_DMPC_LINEAR_U_LOW_V = Reference(
    value=-18.720369605842215,
    rel=1e-9,
    abs=0.0,
    what=(
        "Minimum voltage (V) of the same linear run, step_response(...).u.min(); "
        "docs/dmpc.md: -18.7 V."
    ),
    tolerance="As FAST_DMPC_LINEAR_U_PEAK_V.",
)

# ----------------------------------------------------------------------- MRAC (Eq. 8 fit)
_FIT_TOLERANCE = (
    "Output-error least squares (scipy.optimize.least_squares, xtol = ftol = 1e-8) in a "
    "flat valley (R^2 = 0.5: one second-order model cannot hold both resonances): the "
    "stopping point may move with a scipy release by more than xtol; 1e-4 relative is "
    "still ten times tighter than the docs' quotes and 50-100 times tighter than the "
    "tolerances this test had."
)

MRAC_FIT_A1 = Reference(
    value=0.41893922609109674,
    rel=1e-4,
    abs=0.0,
    what=(
        "a_1 (1/s) of Eq. 8 fitted to the plant's step 0.5 t -> 4 t, "
        "fit_second_order(load_model()).a_1; docs/mrac.md: 0.4189."
    ),
    tolerance=_FIT_TOLERANCE,
)

MRAC_FIT_A0 = Reference(
    value=388.6721678162738,
    rel=1e-4,
    abs=0.0,
    what="a_0 (1/s^2) of the same fit, fit_second_order(load_model()).a_0; docs: 388.67.",
    tolerance=_FIT_TOLERANCE,
)

MRAC_FIT_B = Reference(
    value=126.84413398167828,
    rel=1e-4,
    abs=0.0,
    what=(
        "b (t/(V s^2)) of the same fit, fit_second_order(load_model()).b; docs: 126.84, "
        "the b of Table II's gains gamma_1 = 5 b, gamma_2 = b."
    ),
    tolerance=_FIT_TOLERANCE,
)


# ----------------------------------------------------------------------- regeneration
@cache
def _plant(as_printed: bool = False) -> Any:
    import pavedesign

    return pavedesign.load_model(as_printed=as_printed)


@cache
def _design(dt: float = 0.1, r_w: float | None = None) -> Any:
    from pavedesign.dmpc import design_for_plant

    kw = {} if r_w is None else {"r_w": r_w}
    return design_for_plant(_plant(), dt=dt, **kw)


@cache
def _paper_review() -> Any:
    from pavedesign.review import design_checks

    return design_checks(_design(), 0.5, 4.0)


@cache
def _fast_linear_step() -> Any:
    from pavedesign.review import step_response

    return step_response(_design(0.01, 1e-3), 0.5, 4.0)


@cache
def _fit() -> Any:
    from pavedesign.mrac import fit_second_order

    return fit_second_order(_plant())


def _open_loop_settling() -> float:
    from pavedesign.openloop import open_loop_step

    return float(open_loop_step(_plant()).settling_time_s)


#: name -> the public-API computation that regenerates it
REGENERATORS: dict[str, Callable[[], Any]] = {
    "CORRECTED_PLANT_POLES": lambda: tuple(
        complex(v) for v in np.sort_complex(_plant().linearize().poles)
    ),
    "STATIC_LOAD_24V_T": lambda: float(_plant().static_load(24.0)),
    "VOLTAGE_FOR_4T_V": lambda: float(_plant().voltage_for_load(4.0)),
    "PRINTED_PLANT_FASTEST_POLE": lambda: float(_plant(True).linearize().poles.real.min()),
    "PRINTED_PLANT_FULL_VOLTAGE_FORCE_N": lambda: float(
        _plant(True).static_load(24.0, "load_kN") * 1000.0
    ),
    "OPEN_LOOP_SETTLING_TIME_S": _open_loop_settling,
    "PAPER_DMPC_SPECTRAL_RADIUS": lambda: float(_design().spectral_radius),
    "PAPER_DMPC_U_PEAK_V": lambda: float(_paper_review().u_peak),
    "PAPER_DMPC_OMEGA_CONDITION": lambda: float(_paper_review().omega_condition),
    "FAST_DMPC_LINEAR_U_PEAK_V": lambda: float(np.max(_fast_linear_step().u)),
    "FAST_DMPC_LINEAR_U_LOW_V": lambda: float(np.min(_fast_linear_step().u)),
    "MRAC_FIT_A1": lambda: float(_fit().a_1),
    "MRAC_FIT_A0": lambda: float(_fit().a_0),
    "MRAC_FIT_B": lambda: float(_fit().b),
}


def references() -> dict[str, Reference]:
    """Every :class:`Reference` constant of this module, by name."""
    return {k: v for k, v in globals().items() if isinstance(v, Reference)}


def regenerate(names: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Recompute the reference values through the public API.

    Parameters
    ----------
    names
        Constants to recompute (default: all).

    Returns
    -------
    dict
        ``name -> fresh value``.
    """
    from pavedesign.lti import DiscretizationWarning

    with warnings.catch_warnings():
        # the paper's dt = 0.1 s aliases the 41.3 rad/s mode: known, and tested elsewhere
        warnings.simplefilter("ignore", DiscretizationWarning)
        return {name: REGENERATORS[name]() for name in (names or tuple(REGENERATORS))}


def _source(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(repr(complex(v)) for v in value) + ",)"
    return repr(float(value))


def main(argv: list[str] | None = None) -> int:
    """``--regenerate``: print stored vs fresh values; exit 1 if any is out of tolerance."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--regenerate",
        action="store_true",
        help="recompute every reference value through the public API and print it",
    )
    args = parser.parse_args(argv)
    if not args.regenerate:
        parser.print_help()
        return 0
    fresh = regenerate()
    stale = []
    for name, ref in references().items():
        ok = fresh[name] == ref.approx()
        stale += [] if ok else [name]
        verdict = "ok" if ok else f"OUTSIDE rel={ref.rel:g} abs={ref.abs:g}"
        print(f"{name}: stored {_source(ref.value)}  fresh {_source(fresh[name])}  {verdict}")
    print("\n# fresh values, to paste as value=... above")
    for name, value in fresh.items():
        print(f"{name} = {_source(value)}")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
