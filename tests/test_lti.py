import math

import numpy as np
import pytest
import scipy.signal

from pavedesign.errors import DesignError
from pavedesign.lti import DiscretizationWarning, StateSpace, discretization_diagnostics


@pytest.mark.parametrize("dt", [0.001, 0.01, 0.1])
def test_zoh_poles_are_exp_lambda_dt(plant_load_t, dt):
    sd = plant_load_t.discretize(dt, warn=False)
    expected = np.exp(plant_load_t.poles * dt)
    np.testing.assert_allclose(
        np.sort_complex(sd.poles), np.sort_complex(expected), rtol=1e-9, atol=1e-14
    )


def test_zoh_matches_scipy_cont2discrete(plant_load_t):
    sys = plant_load_t
    BE = np.hstack([sys.B, sys.E])
    Ad, BEd, *_ = scipy.signal.cont2discrete((sys.A, BE, sys.C, np.zeros((1, 3))), 0.1, "zoh")
    sd = sys.discretize(0.1, warn=False)
    np.testing.assert_allclose(sd.A, Ad, rtol=1e-10, atol=1e-13)
    np.testing.assert_allclose(
        np.hstack([sd.B, sd.E]), BEd, rtol=1e-9, atol=1e-12 * np.abs(BEd).max()
    )
    assert sd.dt == 0.1  # stored as given


def test_zoh_and_cvodes_agree_over_a_step(plant, plant_d01):
    F = plant.integrator(0.1)
    x0 = plant.steady_state(5.0)
    d = plant.nominal_disturbance + np.array([2e-5, 50.0])
    x_int = np.array(F(x0, 12.0, d)).ravel()
    x_zoh = plant_d01.A @ x0 + plant_d01.B[:, 0] * 12.0 + plant_d01.E @ d
    assert np.max(np.abs(x_int - x_zoh) / np.abs(x_zoh)) < 1e-8


def test_idas_also_available(plant, plant_d01):
    F = plant.integrator(0.1, "idas")
    x0 = plant.steady_state(0.0)
    x_int = np.array(F(x0, 24.0, plant.nominal_disturbance)).ravel()
    x_zoh = plant_d01.A @ x0 + plant_d01.B[:, 0] * 24.0 + plant_d01.E @ plant.nominal_disturbance
    np.testing.assert_allclose(x_int, x_zoh, rtol=1e-7)


def test_diagnostics_at_paper_sampling_time(plant_load_t):
    diag = discretization_diagnostics(plant_load_t, 0.1)
    assert diag.nyquist == pytest.approx(math.pi / 0.1, rel=1e-15)  # pi/dt, one division
    # independent: the modes from numpy's eigenvalues of the continuous A
    lam = np.linalg.eigvals(plant_load_t.A)
    upper = lam[lam.imag > 0]  # one of each conjugate pair
    zeta = -upper.real / np.abs(upper)
    aliased = np.sort(upper.imag[upper.imag > math.pi / 0.1])
    light = np.sort(np.abs(upper[zeta < 0.1]))
    assert aliased.size == 1 and light.size == 2  # 41.3 rad/s aliases; both modes lightly damped
    # eigenvalues of one matrix by two LAPACK calls: equal to rounding (~1e-14); 1e-9 headroom
    np.testing.assert_allclose(sorted(w for w, _ in diag.above_nyquist), aliased, rtol=1e-9)
    np.testing.assert_allclose(sorted(w for w, _ in diag.lightly_damped), light, rtol=1e-9)
    re = np.abs(lam.real)
    assert diag.stiffness_ratio == pytest.approx(re.max() / re.min(), rel=1e-9)
    with pytest.warns(DiscretizationWarning, match=f"above Nyquist.*{aliased[0]:.1f}"):
        plant_load_t.discretize(0.1)


def test_no_aliasing_warning_at_fine_sampling(plant_load_t):
    assert discretization_diagnostics(plant_load_t, 0.01).above_nyquist == ()


def test_bad_inputs_named():
    with pytest.raises(DesignError, match="A must be square"):
        StateSpace(np.zeros((2, 3)), np.zeros(2), np.zeros((2, 0)), np.zeros(2), 0)
    with pytest.raises(DesignError, match="B has shape"):
        StateSpace(np.eye(2), np.zeros((3, 1)), np.zeros((2, 0)), np.zeros(2), 0)
    with pytest.raises(DesignError, match="NaN or inf"):
        StateSpace(np.array([[np.nan]]), [1.0], np.zeros((1, 0)), [1.0], 0)
    sys = StateSpace(-np.eye(1), [1.0], np.zeros((1, 0)), [1.0], 0)
    with pytest.raises(DesignError, match="dt = -1"):
        sys.discretize(-1)
    with pytest.raises(DesignError, match="method = 'tustin'"):
        sys.discretize(0.1, "tustin")


def test_law_rows_are_the_law_term_by_term(plant):
    """apply_rows(law_rows(law)) is the law's product [C, D] v, term by term (what the
    generated C sums): equal to rounding, 1e-13 of the sum of the terms' magnitudes
    (another summation order); a row without terms gives 0.0."""
    from pavedesign.dmpc import design_for_plant
    from pavedesign.lti import apply_rows, law_rows

    law = design_for_plant(plant, dt=0.01, r_w=1e-3).law()
    u_rows, z_rows = law_rows(law)
    CD = np.hstack([law.C, law.D])[:, : law.n_states + law.n_inputs - law.n_outputs]
    AB = np.hstack([law.A, law.B])
    rng = np.random.default_rng(0)
    for M, rows in ((CD, u_rows), (AB, z_rows)):
        for scale in (1e-3, 1.0, 1e6):
            v = rng.standard_normal(M.shape[1]) * scale
            got = np.array(apply_rows(rows, v.tolist()))
            tol = 1e-13 * (np.abs(M) @ np.abs(v)) + 1e-300
            assert np.all(np.abs(got - M @ v) <= tol)
    assert apply_rows(((),), [1.0]) == [0.0]
