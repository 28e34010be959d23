"""pavedesign.defaults: the one registry of the default controllers."""

from __future__ import annotations

import numpy as np
import pytest

from pavedesign.codegen.generate import default_controller as codegen_default
from pavedesign.defaults import (
    CODEGEN_CLAMP,
    CONTROLLERS,
    FAST_DMPC,
    default_controller,
    default_design,
    default_parameters,
)
from pavedesign.dmpc import ConstrainedDMPC, DMPCController, design_for_plant
from pavedesign.errors import SettingsError
from pavedesign.mrac import DEFAULT_GAMMA, MRAC
from pavedesign.pid import DEFAULT_DT, DEFAULT_GAINS, PID
from pavedesign.report import controller_factories
from pavedesign.report.constraints import ConstraintStudySettings
from pavedesign.tuning.config import StudyConfig
from pavedesign.tuning.evaluate import make_evaluator
from pavedesign.tuning.spaces import ConstrainedDMPCSpace, MRACSpace, PIDSpace


def test_names_and_unknown_name(plant):
    assert CONTROLLERS == ("pid", "mrac", "dmpc", "dmpc_constrained", "dmpc_observer")
    valid = r"\['pid', 'mrac', 'dmpc', 'dmpc_constrained', 'dmpc_observer'\]"
    with pytest.raises(SettingsError, match=r"'lqr'.*" + valid):
        default_controller("lqr", plant)
    with pytest.raises(SettingsError, match="choose one of"):
        default_parameters("DMPC")


def test_each_name_returns_the_documented_object(plant):
    lo, hi = plant.valve_range
    pid = default_controller("pid", plant)
    assert type(pid) is PID
    assert pid.gains == DEFAULT_GAINS and pid.dt == DEFAULT_DT == 0.01
    assert (pid.u_min, pid.u_max) == (lo, hi) == (0.0, 24.0)

    mrac = default_controller("mrac", plant)
    assert type(mrac) is MRAC
    assert tuple(mrac.Gamma) == DEFAULT_GAMMA and mrac.dt == 0.1
    assert (mrac.reference.t_s, mrac.reference.rho) == (20.0, 1.0)  # Table II
    assert (mrac.u_min, mrac.u_max) == (lo, hi)

    dmpc = default_controller("dmpc", plant)
    assert type(dmpc) is DMPCController and dmpc.clamp is False
    d = dmpc.design
    assert (d.a, d.N, d.Np, d.r_w, d.dt) == (0.5, 5, 120, 1.0, 0.1)  # Table II, docs/dmpc.md
    # Same gain as the package's design function with its own defaults: bit for bit,
    # the same computation on the same inputs.
    np.testing.assert_array_equal(d.K, design_for_plant(plant).K)

    cd = default_controller("dmpc_constrained", plant)
    assert type(cd) is ConstrainedDMPC
    np.testing.assert_array_equal(cd.design.K, d.K)  # same computation, exact
    assert cd.window == 10
    assert float(np.min(cd.u_min)) == lo and float(np.max(cd.u_max)) == hi


def test_options_dt_clamp_fast(plant):
    assert default_controller("dmpc", plant, clamp=True).clamp is True
    assert default_controller("pid", plant, dt=0.02).dt == 0.02
    assert default_controller("mrac", plant, dt=0.05).dt == 0.05
    assert default_controller("dmpc", plant, dt=0.2).design.dt == 0.2
    fast = default_controller("dmpc_constrained", plant, fast=True).design
    assert (fast.dt, fast.r_w) == (FAST_DMPC["dt"], FAST_DMPC["r_w"]) == (0.01, 1e-3)
    assert (fast.a, fast.N, fast.Np) == (0.5, 5, 120)
    with pytest.raises(SettingsError, match="clamp = True applies to the unconstrained 'dmpc'"):
        default_controller("mrac", plant, clamp=True)
    with pytest.raises(SettingsError, match="fast = True selects the DMPC design"):
        default_controller("pid", plant, fast=True)


def test_reproduce_codegen_and_tuning_take_the_same_design(plant):
    factories, _ = controller_factories(plant)
    registry = default_design(plant)
    # reproduce
    rep = factories["dmpc"]()
    np.testing.assert_array_equal(rep.design.K, registry.K)
    assert rep.clamp is False
    np.testing.assert_array_equal(factories["dmpc_constrained"]().design.K, registry.K)
    assert factories["pid"]().gains == DEFAULT_GAINS
    # codegen: the same gain, with the registry's one stated departure (the clamp)
    gen = codegen_default("dmpc", plant)
    np.testing.assert_array_equal(gen.design.K, registry.K)
    assert gen.clamp is CODEGEN_CLAMP is True
    assert codegen_default("pid", plant).gains == factories["pid"]().gains
    gen_mrac, rep_mrac = codegen_default("mrac", plant), factories["mrac"]()
    np.testing.assert_array_equal(gen_mrac.Gamma, rep_mrac.Gamma)
    assert gen_mrac.reference == rep_mrac.reference
    # tuning: an evaluator given the registry's parameters designs the same gain.  The
    # evaluator discretises and designs through design_dmpc itself (a cached ZOH model),
    # so equality holds to rounding: 1e-9 relative is far below any design change.
    ev = make_evaluator(StudyConfig("dmpc", duration_s=15.0, window_s=5.0))
    K_tuned = np.asarray(ev.design(default_parameters("dmpc")).K)
    np.testing.assert_allclose(K_tuned, registry.K, rtol=1e-9, atol=0.0)
    mrac = make_evaluator(StudyConfig("mrac", duration_s=15.0, window_s=5.0)).make_controller(
        default_parameters("mrac")
    )
    np.testing.assert_array_equal(mrac.Gamma, rep_mrac.Gamma)
    assert mrac.reference == rep_mrac.reference and mrac.dt == rep_mrac.dt


def test_fixed_values_elsewhere_come_from_the_registry():
    mrac, pid = default_parameters("mrac"), default_parameters("pid")
    assert (MRACSpace().gamma_0, MRACSpace().dt) == (mrac["gamma_0"], mrac["dt"]) == (0.2, 0.1)
    assert (PIDSpace().Tf, PIDSpace().dt) == (pid["Tf"], pid["dt"]) == (0.05, 0.01)
    assert ConstrainedDMPCSpace().window == default_parameters("dmpc_constrained")["window"]
    s = ConstraintStudySettings()
    fast = default_parameters("dmpc", fast=True)
    assert (s.dt, s.r_w, s.a, s.N, s.Np) == tuple(fast[k] for k in ("dt", "r_w", "a", "N", "Np"))
