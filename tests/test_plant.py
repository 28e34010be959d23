import numpy as np
import pytest
from reference_values import (
    CORRECTED_PLANT_POLES,
    PRINTED_PLANT_FASTEST_POLE,
    PRINTED_PLANT_FULL_VOLTAGE_FORCE_N,
    STATIC_LOAD_24V_T,
    VOLTAGE_FOR_4T_V,
)

import pavedesign
from pavedesign.errors import DesignError

G = 9.80665


def test_linearize_matches_eq6_by_hand(plant, eq6_by_hand):
    sys = plant.linearize("pressure")
    A, B, E = eq6_by_hand(plant.params)
    np.testing.assert_allclose(sys.A, A, rtol=1e-14)
    np.testing.assert_allclose(sys.B, B, rtol=1e-14)
    np.testing.assert_allclose(sys.E, E, rtol=1e-14)
    np.testing.assert_array_equal(sys.C, [[0, 0, 0, 0, 1]])
    assert sys.state_names == ("x", "v_x", "y", "v_y", "p")
    assert sys.disturbance_names == ("Q_B", "F_d")


def test_eigenvalues_of_corrected_model(plant, eq6_by_hand):
    lam = np.sort_complex(plant.linearize().poles)
    # independent: numpy's eigenvalues of Eq. 6 typed in by hand (LAPACK agrees with itself
    # to ~1e-14 relative on this matrix; 1e-9 is rounding headroom, not model slack)
    by_hand = np.sort_complex(np.linalg.eigvals(eq6_by_hand(plant.params)[0]))
    np.testing.assert_allclose(lam, by_hand, rtol=1e-9)
    # the model file's modes (-4536 1/s, 19.7 and 41.3 rad/s) as the docs quote them
    assert tuple(lam) == CORRECTED_PLANT_POLES.approx()


def test_full_voltage_gives_the_papers_load_range(plant, static_output_by_hand):
    P = plant.params
    # independent: the equilibrium of Eq. 6 by hand; one 5x5 solve each, so the two agree
    # to rounding (~1e-13); 1e-12 relative
    load_24 = static_output_by_hand(P, 24.0)
    assert plant.static_load(24.0) == pytest.approx(load_24, rel=1e-12)
    assert load_24 == STATIC_LOAD_24V_T.approx()  # the top of the load range, ~7.87 t
    p0 = plant.steady_state(0.0)[4]
    # pump term of Eq. 6, kept as printed: a negative pressure at 0 V
    assert p0 == pytest.approx(static_output_by_hand(P, 0.0, "pressure"), rel=1e-12) and p0 < 0
    # the outputs differ by exact unit factors (g, 1000 and the two cylinders)
    assert plant.static_load(24.0, "load_kN") == pytest.approx(load_24 * G, rel=1e-12)
    force = plant.static_load(24.0, "force")
    assert force == pytest.approx(load_24 * G * 1000 / P["n_cylinders"], rel=1e-12)
    assert force == pytest.approx(static_output_by_hand(P, 24.0, "force"), rel=1e-12)


def test_printed_values_give_a_useless_plant(plant_printed, eq6_by_hand, static_output_by_hand):
    P = plant_printed.params
    fastest = plant_printed.linearize().poles.real.min()
    # independent: numpy's eigenvalues of Eq. 6 by hand with the printed values
    by_hand = np.linalg.eigvals(eq6_by_hand(P)[0]).real.min()
    assert fastest == pytest.approx(by_hand, rel=1e-9)
    assert fastest == PRINTED_PLANT_FASTEST_POLE.approx()  # -4.7e9 1/s
    total_force_N = plant_printed.static_load(24.0, "load_kN") * 1000
    by_hand_N = static_output_by_hand(P, 24.0, "load_kN") * 1000
    assert total_force_N == pytest.approx(by_hand_N, rel=1e-9)
    assert total_force_N == PRINTED_PLANT_FULL_VOLTAGE_FORCE_N.approx()  # 0.07 N, not 80 kN


def test_voltage_for_load_inverts_static_map(plant):
    v = plant.voltage_for_load(4.0)
    assert plant.static_load(v) == pytest.approx(4.0, rel=1e-12)
    assert v == VOLTAGE_FOR_4T_V.approx()  # the paper's 4 t operating point, 12.22 V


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


# ------------------------------------------- matrices that are not finite (issue 28, item 9)
@pytest.mark.parametrize(
    ("model", "name", "value", "needle"),
    [
        ("apt_load_system", "beta_e", 1e300, "beta_e = 1e+300 Pa (plausible 1e+08 to 3e+09 Pa)"),
        ("apt_load_system", "M", 1e-300, "M = 1e-300 kg (plausible 0.01 to 1000 kg)"),
        ("apt_load_system", "V_b", 1e-300, "V_b = 1e-300 m^3 (plausible 1e-06 to 1 m^3)"),
        ("apt_physical", "beta_e", 1e300, "beta_e = 1e+300 Pa"),
    ],
)
def test_a_linear_model_that_is_not_finite_names_its_parameter(model, name, value, needle):
    """A plant built around the model file's check (its parameters replaced in the API):
    the linearisation names the parameter, instead of "A contains NaN or inf"."""
    import dataclasses
    from types import MappingProxyType

    from pavedesign.modelfile import read_model_file
    from pavedesign.plant import Plant

    spec = read_model_file(model)
    params = {**spec.params, name: value}
    plant = Plant(dataclasses.replace(spec, params=MappingProxyType(params)))
    with pytest.raises(DesignError, match=r"the linear model's [ABE]\[\d, \d\] = ") as err:
        plant.linearize("load_t", u0=[12.0], x0=np.zeros(5))
    assert f"it comes from {needle}" in str(err.value)
    assert "bring it into its plausible range" in str(err.value)
