import numpy as np
import pytest

import pavedesign
from pavedesign.errors import DesignError

G = 9.80665


def eq6_by_hand(P):
    """Eq. 6 typed in from the paper (spool voltage sign from Eq. 2)."""
    M, m, KQ, Kl, Vb, be = P["M"], P["m"], P["K_Q"], P["K_l"], P["V_b"], P["beta_e"]
    ke, A2, Bc, kq, kc1, A = P["k_e"], P["A_2"], P["B_c"], P["k_q"], P["k_c1"], P["A"]
    Bs, ks, kv = P["B_s"], P["k_s"], P["k_v"]
    Am = np.array(
        [
            [0, 1, 0, 0, 0],
            [-ke / M, -Bc / M, 0, 0, A2 / M],
            [0, 0, 0, 1, 0],
            [0, 0, -ks / m, -Bs / m, -A / m],
            [be * KQ / Vb, 0, be * kq / Vb, 0, -be * (Kl + kc1) / Vb],
        ]
    )
    Bm = np.array([[0], [0], [0], [A * kv / m], [0]])
    Em = np.array([[0, 0], [0, -1 / M], [0, 0], [0, 0], [-be / Vb, 0]])
    return Am, Bm, Em


def test_linearize_matches_eq6_by_hand(plant):
    sys = plant.linearize("pressure")
    A, B, E = eq6_by_hand(plant.params)
    np.testing.assert_allclose(sys.A, A, rtol=1e-14)
    np.testing.assert_allclose(sys.B, B, rtol=1e-14)
    np.testing.assert_allclose(sys.E, E, rtol=1e-14)
    np.testing.assert_array_equal(sys.C, [[0, 0, 0, 0, 1]])
    assert sys.state_names == ("x", "v_x", "y", "v_y", "p")
    assert sys.disturbance_names == ("Q_B", "F_d")


def test_eigenvalues_of_corrected_model(plant):
    lam = np.sort_complex(plant.linearize().poles)
    expected = np.sort_complex(
        np.array(
            [
                -4535.76187,
                -0.0733255 + 19.7137887j,
                -0.0733255 - 19.7137887j,
                -0.5989711 + 41.3065634j,
                -0.5989711 - 41.3065634j,
            ]
        )
    )
    np.testing.assert_allclose(lam, expected, rtol=1e-6)


def test_full_voltage_gives_the_papers_load_range(plant):
    assert plant.static_load(24.0) == pytest.approx(7.8687, abs=1e-4)
    p0 = plant.steady_state(0.0)[4]
    assert p0 == pytest.approx(-45168.68, rel=1e-5)  # pump term of Eq. 6, kept as printed
    assert plant.static_load(24.0, "load_kN") == pytest.approx(7.8687 * G, rel=1e-4)
    assert plant.static_load(24.0, "force") == pytest.approx(7.8687 * G * 1000 / 2, rel=1e-4)


def test_printed_values_give_a_useless_plant(plant_printed):
    fastest = plant_printed.linearize().poles.real.min()
    assert fastest == pytest.approx(-4.676e9, rel=1e-3)
    total_force_N = plant_printed.static_load(24.0, "load_kN") * 1000
    assert total_force_N == pytest.approx(0.0741, abs=5e-4)


def test_voltage_for_load_inverts_static_map(plant):
    v = plant.voltage_for_load(4.0)
    assert plant.static_load(v) == pytest.approx(4.0, rel=1e-12)
    assert v == pytest.approx(12.2218, abs=1e-3)


def test_parameter_jacobian_matches_finite_differences(plant):
    x = plant.steady_state(10.0)
    J = plant.parameter_jacobian(x, np.array([10.0]))
    theta = plant.parameter_vector
    i = list(pavedesign.plant.PARAMETER_NAMES).index("k_v")
    h = theta[i] * 1e-6
    tp, tm = theta.copy(), theta.copy()
    tp[i] += h
    tm[i] -= h
    d = plant.nominal_disturbance
    f_plus = np.array(plant.f_param(x, 10.0, d, tp))
    fd = (f_plus - np.array(plant.f_param(x, 10.0, d, tm))) / (2 * h)
    np.testing.assert_allclose(J[:, i], fd.ravel(), rtol=1e-6, atol=1e-12)
    assert J[3, i] == pytest.approx(plant.params["A"] * 10.0 / plant.params["m"])


def test_unknown_output_named(plant):
    with pytest.raises(DesignError, match="output = 'load'.*load_t"):
        plant.linearize("load")
