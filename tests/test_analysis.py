"""Stable region of the MRAC over (gamma_1, gamma_2), by simulation of the full plant."""

from __future__ import annotations

import numpy as np
import pytest

from pavedesign.analysis import stability_map
from pavedesign.errors import SettingsError
from pavedesign.mrac import StateSpaceMRAC


@pytest.fixture(scope="module")
def smap(plant):
    return stability_map(plant, [0.01, 0.05, 5.0], [0.002, 0.01, 1.0], dt=0.1)


def test_map_shape_and_classification(smap):
    assert smap.stable.shape == (3, 3) and smap.tracking_error.shape == (3, 3)
    assert smap.controller == "mrac" and smap.scenario == "step"
    # Defaults (0.05, 0.01) and the slow gains track; Table II (5, 1) does not.
    assert smap.is_stable(0.05, 0.01)
    assert smap.stable[1, 1] and smap.tracking_error[1, 1] < 1e-3
    assert not smap.is_stable(5.0, 1.0)
    assert smap.tracking_error[2, 2] > 1.0 and smap.saturated_fraction[2, 2] > 0.5
    # Large gamma_1 fails for every gamma_2; the projection bounds theta regardless.
    assert not smap.stable[2].any()
    assert np.all(smap.theta_peak <= 10.0 + 1e-12)
    assert np.array_equal(smap.stable, (smap.tracking_error <= 0.02) & smap.stable)


def test_map_with_a_custom_controller(plant):
    m = stability_map(
        plant,
        [0.005],
        [0.0005],
        make_controller=lambda a, b: StateSpaceMRAC(gamma_x=(a, b), gamma_r=a),
    )
    assert m.controller == "mrac_ss" and m.stable[0, 0]


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"gamma_1": []}, "gamma_1"),
        ({"gamma_2": [0.0]}, "gamma_2"),
        ({"tol": 1.5}, "tol"),
        ({"window_s": 100.0}, "window_s"),
    ],
)
def test_map_rejects_bad_settings(plant, kwargs, field):
    args = {"gamma_1": [0.05], "gamma_2": [0.01]} | kwargs
    with pytest.raises(SettingsError, match=field):
        stability_map(plant, **args)


# --------------------------------------------------------------------------- loop margins
import control as ct  # noqa: E402

from pavedesign.analysis import LoopAnalysis, loop, margins  # noqa: E402
from pavedesign.defaults import default_controller, default_design  # noqa: E402
from pavedesign.dmpc import DMPCController  # noqa: E402
from pavedesign.lti import StateSpace, frequency_response  # noqa: E402
from pavedesign.pid import max_sensitivity  # noqa: E402
from pavedesign.review import design_checks  # noqa: E402

LOOPS = [("pid", None), ("pid", 0.1), ("mrac", None), ("mrac", 0.01), ("dmpc", None),
         ("dmpc", 0.01)]  # fmt: skip


@pytest.fixture(scope="module")
def loops(plant) -> dict[tuple[str, float | None], LoopAnalysis]:
    return {(n, dt): loop(plant, default_controller(n, plant, dt=dt)) for n, dt in LOOPS}


def _ct(a: LoopAnalysis):
    return ct.ss(a.L.A, a.L.B, a.L.C, a.L.D, a.dt)


@pytest.mark.parametrize("key", LOOPS)
def test_loop_closes_to_the_controllers_closed_loop(loops, key):
    """L closed with u = -L u has the eigenvalues of lti.feedback's loop (the law's own)."""
    a = loops[key]
    ev_L = np.sort_complex(np.linalg.eigvals(a.L.A - a.L.B @ a.L.C))
    ev_cl = np.sort_complex(np.linalg.eigvals(a.closed_loop.A))
    # same matrices up to the ordering of states: eigenvalues agree to rounding
    assert np.allclose(ev_L, ev_cl, atol=1e-9)
    assert a.L.dt == a.dt and a.L.n_inputs == 1 and a.L.n_outputs == 1


@pytest.mark.parametrize("key", LOOPS)
def test_frequency_response_against_python_control(loops, key):
    a = loops[key]
    w = a.frequency_grid()[::97]
    ours = a.frequency_response(w)
    theirs = _ct(a)(np.exp(1j * w * a.dt))
    # both solve (zI - A) x = B: agreement to a few ulps of |L| (which reaches ~150)
    assert np.allclose(ours, np.ravel(theirs), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("key", LOOPS)
def test_margins_against_python_control(loops, key):
    """stability_margins on the same L, from its frequency response on the same grid
    (python-control's 'poly' method loses the lightly damped mode in these 10-16th order
    polynomials: it falls back to its own, coarser grid, which misses the 19.7 rad/s
    resonance's width of 0.07 rad/s)."""
    a = loops[key]
    m = a.margins
    w = a.frequency_grid()
    Lw = a.frequency_response(w)
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins((np.abs(Lw), np.degrees(np.angle(Lw)), w))
    # crossings refined by root finding on both sides: 1e-4 relative covers the
    # interpolation of python-control's FRD (smooth spline) on this grid
    if m.w_phase_margin == m.w_phase_margin:  # a gain crossover exists
        assert m.phase_margin_deg == pytest.approx(pm, abs=0.05)
        assert m.w_phase_margin == pytest.approx(wgc, rel=1e-4)
    else:
        assert pm == np.inf
    interior = 0 < m.w_gain_margin < m.nyquist
    if interior:
        assert m.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-3)
        assert m.w_gain_margin == pytest.approx(wpc, rel=1e-4)
    elif m.gain_margin_db == np.inf:
        assert gm == np.inf
    if 0 < m.w_ms < m.nyquist * (1 - 1e-6):  # python-control finds only interior minima of |1 + L|
        assert m.Ms == pytest.approx(1 / sm, rel=1e-6)
        assert m.w_ms == pytest.approx(wms, rel=1e-4)
    dm, dgm, dpm = ct.disk_margins(_ct(a), w)
    # python-control takes the grid's maximum; ours refines it: equal to the grid's step
    assert m.disk_margin == pytest.approx(dm, rel=1e-4)
    assert m.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-4)
    assert m.disk_gain_margin_db == pytest.approx(dgm, rel=1e-3)


def test_mrac_margin_at_dc_against_python_control_poly(loops):
    """The frozen MRAC's L = theta_2 G is of the plant's order, where python-control's
    polynomial method is accurate; its final theta_2 < 0 puts L(1) on the negative real
    axis, so the gain margin is read at omega = 0."""
    a = loops[("mrac", None)]
    gm, pm, sm, wpc, wgc, wms = ct.stability_margins(_ct(a), method="poly")
    assert wpc == 0.0 and a.margins.w_gain_margin == 0.0
    # both evaluate L(1) exactly: rounding only
    assert a.margins.gain_margin_db == pytest.approx(20 * np.log10(gm), abs=1e-9)
    # at the 19.7 rad/s resonance the polynomial roots lose digits (its PM is off by
    # 0.04 deg, where |L| = 1 is checked exactly in test_sensitivity_invariants): compare
    # the crossover at 0.2 deg and the peak at 1e-4
    assert a.margins.phase_margin_deg == pytest.approx(pm, abs=0.2)
    assert a.margins.Ms == pytest.approx(1 / sm, rel=1e-4)


@pytest.mark.parametrize("key", LOOPS)
def test_sensitivity_invariants(loops, key):
    a = loops[key]
    w = a.frequency_grid()
    S, T = a.sensitivity(w), a.complementary_sensitivity(w)
    Lw = a.frequency_response(w)
    # S + T = 1 identically; rounding of the division only
    assert np.allclose(S + T, 1.0, atol=1e-12 * max(1.0, float(np.max(np.abs(Lw)))))
    m = a.margins
    # Ms = 1 / min |L + 1|: the grid's minimum distance bounds the refined peak from below,
    # and the refinement moves it by less than the grid's curvature (1e-3 relative)
    assert m.Ms >= 1 / np.min(np.abs(Lw + 1)) * (1 - 1e-12)
    if 0 < m.w_ms < m.nyquist * (1 - 1e-6):
        assert m.Ms == pytest.approx(1 / np.min(np.abs(Lw + 1)), rel=1e-3)
    assert m.Mt >= np.max(np.abs(T)) * (1 - 1e-12)
    # the disk margin's balanced S - T/2 bounds: alpha <= 2/Ms... |S - T|/2 >= |S| - 1/2
    assert m.disk_margin <= 1 / (m.Ms - 0.5) + 1e-12
    # |L(w_pm)| = 1 and arg L(w_gm) = -180 deg at the crossovers
    for wc in m.gain_crossovers:
        assert abs(a.frequency_response([wc])[0]) == pytest.approx(1.0, abs=1e-9)
    for wp in m.phase_crossovers:
        if 0 < wp < m.nyquist:
            assert a.frequency_response([wp])[0].imag == pytest.approx(0.0, abs=1e-9)


def test_pid_loop_is_the_laws_transfer_function(loops, plant):
    """L of the PID by hand from pid_law's equations: I(k+1) = I(k) + Ki h e(k) enters
    v(k) one sample later, C(z) = Kp + Ki h/(z - 1) + Kd (1 - 1/z)/(Tf + h - Tf/z).

    pid.max_sensitivity (the MIGO tuning's constraint) reads the same loop (before issue
    13 it wrote Ki h z/(z - 1), an integrator without that sample: Ms 1.40 against the
    law's 1.33)."""
    pid = default_controller("pid", plant)
    g, h = pid.gains, pid.dt
    sd = plant.linearize("load_t").discretize(h, warn=False)
    a = loops[("pid", None)]
    w = a.frequency_grid()[::50]
    z = np.exp(1j * w * h)
    G = frequency_response(sd, w)[:, 0, 0]
    C = g.Kp + g.Ki * h / (z - 1) + g.Kd * (1 - 1 / z) / (g.Tf + h - g.Tf / z)
    # two evaluations of the same rational function: rounding, scaled by |L|
    assert np.allclose(a.frequency_response(w), C * G, rtol=1e-9, atol=1e-12)
    ms_tuning = max_sensitivity(g, sd.A, sd.B[:, 0], sd.C[0], h)
    # one loop, the same margins computation: rounding only
    assert ms_tuning == pytest.approx(a.margins.Ms, abs=1e-9)


def test_design_and_controller_give_the_same_loop(plant, loops):
    design = default_design(plant)
    a = loop(plant, design)
    b = loop(plant, DMPCController(design))
    assert np.array_equal(a.L.A, b.L.A) and a.margins == b.margins == loops[("dmpc", None)].margins


def test_dmpc_review_reports_the_loops_margins(plant, loops):
    design = default_design(plant)
    rev = design_checks(design)
    # the review's loop is on the design's own ZOH model, the same matrices as loop()'s
    assert rev.margins is not None
    assert rev.margins.gain_margin_db == pytest.approx(
        loops[("dmpc", None)].margins.gain_margin_db, rel=1e-9
    )
    assert rev.margins.Ms == pytest.approx(loops[("dmpc", None)].margins.Ms, rel=1e-9)
    assert "PM" in str(rev) and f"Ms {rev.margins.Ms:.3f}" in str(rev)


def test_mrac_frozen_at_given_theta(plant):
    """theta_2 alone closes the loop: L = theta_2 G (theta_1 feeds the reference only)."""
    mrac = default_controller("mrac", plant)
    a = loop(plant, mrac, theta=(3.0, 0.5))
    b = loop(plant, mrac, theta=(-1.0, 0.5))
    w = np.array([0.5, 5.0, 19.7])
    G = frequency_response(plant.linearize("load_t").discretize(mrac.dt, warn=False), w)
    assert np.allclose(a.frequency_response(w), 0.5 * G[:, 0, 0], rtol=1e-12)
    assert a.margins == b.margins
    assert "theta_2 = 0.5" in a.frozen


def test_loop_errors(plant):
    from pavedesign.errors import DesignError, SettingsError

    with pytest.raises(SettingsError, match="theta"):
        loop(plant, default_controller("pid", plant), theta=(1.0, 1.0))
    with pytest.raises(SettingsError, match="no linear law"):
        loop(plant, object())
    cont = StateSpace(np.array([[-1.0]]), np.array([[1.0]]), np.zeros((1, 0)),
                      np.array([[1.0]]), np.zeros((1, 1)))  # fmt: skip
    with pytest.raises(DesignError, match="discrete"):
        margins(cont)
    with pytest.raises(DesignError, match="pi/dt"):
        margins(loop(plant, default_controller("pid", plant)).L, np.array([1.0, 400.0]))


def test_margins_of_a_known_loop():
    """L = k/(z - 1) (integrator): closed-loop pole 1 - k; phase crossover at Nyquist where
    L(-1) = -k/2, so GM = 2/k; |L| = 1 where |e^{jwh} - 1| = k."""
    k, h = 0.5, 0.1
    L = StateSpace(np.array([[1.0]]), np.array([[1.0]]), np.zeros((1, 0)), np.array([[k]]),
                   np.zeros((1, 1)), h)  # fmt: skip
    m = margins(L)
    assert m.gain_margin_db == pytest.approx(20 * np.log10(2 / k), abs=1e-9)
    assert m.w_gain_margin == pytest.approx(np.pi / h)
    wc = 2 * np.arcsin(k / 2) / h  # |e^{jwh} - 1| = 2 sin(wh/2) = k
    assert m.w_phase_margin == pytest.approx(wc, rel=1e-9)
    # arg L = -arg(e^{jwh} - 1) = -(pi/2 + wh/2): PM = 90 deg - wh/2
    assert m.phase_margin_deg == pytest.approx(90 - np.degrees(wc * h / 2), abs=1e-7)
    assert m.delay_margin_s == pytest.approx(np.radians(m.phase_margin_deg) / wc, rel=1e-9)
