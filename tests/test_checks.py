"""pavedesign.checks: one module of argument checks for designs, controllers and spaces."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import pavedesign
from pavedesign.checks import (
    check_fraction,
    check_laguerre_parameters,
    check_ms_max,
    check_Np,
    check_pid_gains,
    check_positive,
    check_positive_int,
    check_r_w,
    check_reference_model,
    check_valve_limits,
    check_vector,
)
from pavedesign.dmpc import ConstrainedDMPC, DMPCController, design_dmpc, design_for_plant
from pavedesign.errors import DesignError, PavedesignError, SettingsError
from pavedesign.mrac import MRAC, StateSpaceMRAC, reference_model
from pavedesign.pid import PID, PIDGains
from pavedesign.tuning.spaces import (
    ConstrainedDMPCSpace,
    DMPCSpace,
    FloatRange,
    MRACSpace,
    PIDSpace,
)

PAPER = {"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0}


def test_messages_name_field_value_and_fix():
    with pytest.raises(
        SettingsError, match=r"u_min = 24\.0 V >= u_max = 0\.0 V; .*e\.g\. 0 and 24 V"
    ):
        check_valve_limits(24.0, 0.0)
    with pytest.raises(SettingsError, match=r"u_min = nan, u_max = 24 must be finite"):
        check_valve_limits(math.nan, 24)
    with pytest.raises(DesignError, match=r"valve_range = \(5, 5\).*u_min < u_max"):
        check_valve_limits(5, 5, name="valve_range", error=DesignError)
    with pytest.raises(SettingsError, match=r"dt = 0 must be a positive finite number \(s\)"):
        check_positive("dt", 0, what="s")
    with pytest.raises(SettingsError, match=r"gamma = -1 must be a finite number >= 0"):
        check_positive("gamma", -1, allow_zero=True)
    with pytest.raises(SettingsError, match=r"tol = 1 must be a fraction in \(0, 1\), e\.g\. 0\.0"):
        check_fraction("tol", 1, what="e.g. 0.02")
    with pytest.raises(SettingsError, match=r"rel_spread = nan must be a fraction in \[0, 1\)"):
        check_fraction("rel_spread", math.nan, allow_zero=True)
    assert check_fraction("rel_spread", 0, allow_zero=True) == 0.0  # [0, 1): 0 admissible
    with pytest.raises(DesignError, match=r"ms_max = 1\.0 must be > 1 \(1\.4 is the MIGO"):
        check_ms_max(1.0)
    with pytest.raises(SettingsError, match=r"window = 2\.5 must be an integer >= 1 \(samples\)"):
        check_positive_int("window", 2.5, what="samples")
    with pytest.raises(DesignError, match=r"r_w = 0 must be > 0 .*e\.g\. r_w = 1\.0"):
        check_r_w(0)
    with pytest.raises(DesignError, match=r"Np = True must be an integer >= 1"):
        check_Np(True)
    with pytest.raises(DesignError, match=r"a = 1\.0 is outside 0 <= a < 1"):
        check_laguerre_parameters(1.0, 5)
    with pytest.raises(DesignError, match=r"rho = 0 must be a positive finite number \(Eq\. 23\)"):
        check_reference_model(20.0, 0)
    with pytest.raises(SettingsError, match=r"Kd = -1"):
        check_pid_gains(0.0, 1.0, -1.0, 0.05)
    with pytest.raises(SettingsError, match=r"theta = \[1\.0, inf\] must be 2 finite numbers"):
        check_vector("theta", [1.0, math.inf], 2)
    # errors also keep the built-in class
    assert issubclass(SettingsError, ValueError) and issubclass(DesignError, PavedesignError)


def test_checks_return_validated_values():
    assert check_valve_limits(np.float64(0.0), 24) == (0.0, 24.0)
    assert check_positive_int("n", np.int64(3)) == 3
    assert check_laguerre_parameters(0, 5) == (0.0, 5)
    np.testing.assert_array_equal(check_vector("x", (1, 2), 2), [1.0, 2.0])


def test_every_controller_checks_the_valve_range_the_same_way(plant):
    """One check, one message, for the four controllers (before: two checks, three texts)."""
    paper_design = design_for_plant(plant)
    messages = set()
    for make in (
        lambda: DMPCController(paper_design, u_min=24.0, u_max=0.0),
        lambda: ConstrainedDMPC(paper_design, 24.0, 0.0),
        lambda: MRAC(u_min=24.0, u_max=0.0),
        lambda: StateSpaceMRAC(u_min=24.0, u_max=0.0),
        lambda: PID(u_min=24.0, u_max=0.0),
    ):
        with pytest.raises(SettingsError) as info:
            make()
        messages.add(str(info.value))
    assert messages == {str(_raises(lambda: check_valve_limits(24.0, 0.0)))}


def _raises(f):
    try:
        f()
    except PavedesignError as e:
        return e
    raise AssertionError("no error")


def _accepts(f) -> bool:
    try:
        f()
    except PavedesignError:
        return False
    return True


@pytest.mark.parametrize(
    ("field", "values", "design"),
    [
        ("a", (-0.1, 0.0, 0.5, 0.999, 1.0, math.nan), "dmpc"),
        ("N", (0, 1, 7, -3), "dmpc"),
        ("Np", (0, 1, 120), "dmpc"),
        ("r_w", (-1.0, 0.0, 1e-9, 1.0, math.inf), "dmpc"),
        ("dt", (-0.1, 0.0, 0.01), "dmpc"),
        ("window", (0, 1, 10), "dmpc_constrained"),
        ("gamma_1", (-1e-3, 0.0, 0.05), "mrac"),
        ("gamma_0", (-1.0, 0.0, 0.2, math.nan), "mrac"),
        ("t_s", (-1.0, 0.0, 20.0), "mrac"),
        ("rho", (0.0, 1.0, math.inf), "mrac"),
        ("Kp", (-0.01, 0.0, 0.03), "pid"),
        ("Ki", (-1.0, 0.0, 0.5), "pid"),
        ("Tf", (0.0, 0.05), "pid"),
    ],
)
def test_space_admits_exactly_what_the_design_admits(plant_d01, field, values, design):
    """A fixed value in a search space is accepted iff the design/controller accepts it."""
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    build = {
        "dmpc": (
            DMPCSpace,
            lambda v: design_dmpc(A, B, C, **{**PAPER, "dt": 0.1, field: v}),
        ),
        "dmpc_constrained": (
            ConstrainedDMPCSpace,
            lambda v: ConstrainedDMPC(design_dmpc(A, B, C, **PAPER, dt=0.1), window=v),
        ),
        "mrac": (
            MRACSpace,
            lambda v: (
                MRAC(reference_model(**{"t_s": 20.0, "rho": 1.0, field: v}))
                if field in ("t_s", "rho")
                else MRAC(**{field: v})
            ),
        ),
        "pid": (
            PIDSpace,
            lambda v: PID(PIDGains(**{"Kp": 0.0, "Ki": 0.5, "Kd": 0.0, "Tf": 0.05, field: v})),
        ),
    }
    space, make = build[design]
    verdicts = [
        (_accepts(lambda v=v: space(**{field: v})), _accepts(lambda v=v: make(v))) for v in values
    ]
    assert [s for s, _ in verdicts] == [d for _, d in verdicts], verdicts
    assert any(s for s, _ in verdicts) and not all(s for s, _ in verdicts)  # both kinds seen


def test_range_endpoints_and_points_use_the_design_checks():
    with pytest.raises(SettingsError, match=r"r_w = 0\.0 must be > 0.*change the search space"):
        DMPCSpace(r_w=FloatRange(0.0, 1.0))
    space = DMPCSpace()
    point = {"a": 0.5, "N": 5, "Np": 120, "r_w": 1.0, "dt": 0.1}
    assert space.check_point(point) == point
    with pytest.raises(SettingsError, match=r"Np = 0 must be an integer >= 1"):
        space.check_point({**point, "Np": 0})
    with pytest.raises(SettingsError, match=r"must give exactly \['a', 'N', 'Np', 'r_w', 'dt'\]"):
        space.check_point({"a": 0.5})


def test_each_check_is_defined_once_in_the_package():
    root = Path(pavedesign.__file__).parent
    defs: dict[str, list[str]] = {}
    pattern = re.compile(r"^def (check_\w+|_check_r_w|_check_Np|check_limits)\(", re.M)
    for path in root.rglob("*.py"):
        for name in pattern.findall(path.read_text()):
            defs.setdefault(name.lstrip("_"), []).append(str(path.relative_to(root)))
    for name in ("check_valve_limits", "check_r_w", "check_Np", "check_laguerre_parameters"):
        assert defs[name] == ["checks.py"], (name, defs[name])
    assert "check_limits" not in defs  # merged into check_valve_limits
