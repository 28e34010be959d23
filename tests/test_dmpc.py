import io
import math

import numpy as np
import pytest
import scipy.linalg
from reference_values import (
    PAPER_DMPC_OMEGA_CONDITION,
    PAPER_DMPC_SPECTRAL_RADIUS,
    PAPER_DMPC_U_PEAK_V,
)

from pavedesign.dmpc import (
    DEFAULT_R_W,
    DMPCController,
    augmented_model,
    classical_dmpc,
    design_dmpc,
    design_for_plant,
)
from pavedesign.errors import DesignError, SettingsError
from pavedesign.laguerre import laguerre_network
from pavedesign.loop import Measurement, as_loop_controller
from pavedesign.review import design_checks, design_review, step_response

PAPER = {"a": 0.5, "N": 5, "Np": 120}


@pytest.fixture(scope="module")
def paper_design(plant):
    return design_for_plant(plant)


def naive_classical_gain(Ae, Be, Ce, Nc, Np, r_w):
    """Wang ch. 1, Eq. 1.8-1.12, with explicit matrix powers (independent of the package)."""
    F = np.vstack([Ce @ np.linalg.matrix_power(Ae, i) for i in range(1, Np + 1)])
    Phi = np.zeros((Np, Nc))
    for i in range(Np):
        for j in range(min(i + 1, Nc)):
            Phi[i, j] = (Ce @ np.linalg.matrix_power(Ae, i - j) @ Be)[0, 0]
    dU = np.linalg.solve(Phi.T @ Phi + r_w * np.eye(Nc), Phi.T @ F)
    return dU[:1]


def naive_omega_psi(Ae, Be, Ce, A_l_list, L0_list, Np, r_w_list):
    """Eq. 35, 37, 38 literally: sums over m with matrix powers, Q = C_e^T C_e, MIMO blocks."""
    Q = Ce.T @ Ce
    pw = [np.linalg.matrix_power(Ae, j) for j in range(Np + 1)]
    Ls = []  # L(i)^T blocks, (n_u, N_total)
    for i in range(Np):
        blocks = [
            np.linalg.matrix_power(Al, i) @ L0 for Al, L0 in zip(A_l_list, L0_list, strict=True)
        ]
        Ls.append(scipy.linalg.block_diag(*[b[None, :] for b in blocks]))
    Nt = Ls[0].shape[1]
    Omega = np.zeros((Nt, Nt))
    Psi = np.zeros((Nt, Ae.shape[0]))
    for m in range(1, Np + 1):
        phiT = sum(pw[m - i - 1] @ Be @ Ls[i] for i in range(m))
        Omega += phiT.T @ Q @ phiT
        Psi += phiT.T @ Q @ pw[m]
    Omega += np.diag(
        np.concatenate([[r] * L0.size for r, L0 in zip(r_w_list, L0_list, strict=True)])
    )
    return Omega, Psi, Ls[0]


def rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


# ----------------------------------------------------------------- augmented model
def test_augmented_model_propagates_increments(plant_d01):
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    Ae, Be, Ce = augmented_model(A, B, C)
    assert Ae.shape == (6, 6) and Be.shape == (6, 1) and Ce.shape == (1, 6)
    rng = np.random.default_rng(1)
    x0 = rng.normal(size=5) * np.abs(np.linalg.solve(np.eye(5) - A, B[:, 0]))
    u = rng.uniform(0, 24, size=12)
    xs = [x0]
    for uk in u:
        xs.append(A @ xs[-1] + B[:, 0] * uk)
    for k in range(1, 11):
        xe = np.concatenate([xs[k] - xs[k - 1], C @ xs[k]])
        xe_next = Ae @ xe + Be[:, 0] * (u[k] - u[k - 1])
        np.testing.assert_allclose(xe_next[:5], xs[k + 1] - xs[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Ce @ xe_next, C @ xs[k + 1], rtol=1e-12)


# ----------------------------------------------------------------- equivalences
@pytest.mark.parametrize("Nc", [1, 3, 5, 12])
def test_a_zero_equals_classical_dmpc(plant_d01, Nc):
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    Np, r_w = 60, 0.5
    d = design_dmpc(A, B, C, a=0.0, N=Nc, Np=Np, r_w=r_w)
    K_ref = naive_classical_gain(d.Ae, d.Be, d.Ce, Nc, Np, r_w)
    assert rel(d.K, K_ref) < 1e-9
    # and the package's classical DMPC (the benchmarks' baseline) agrees too
    assert rel(classical_dmpc(d.Ae, d.Be, d.Ce, Nc=Nc, Np=Np, r_w=r_w).K, K_ref) < 1e-9


@pytest.mark.parametrize("r_w", [DEFAULT_R_W, 0.1])
def test_long_horizon_equals_dlqr(plant_d01, r_w):
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    d = design_dmpc(A, B, C, a=0.0, N=300, Np=300, r_w=r_w)
    Q = d.Ce.T @ d.Ce
    P = scipy.linalg.solve_discrete_are(d.Ae, d.Be, Q, np.array([[r_w]]))
    K_lqr = np.linalg.solve(r_w + d.Be.T @ P @ d.Be, d.Be.T @ P @ d.Ae)
    assert rel(d.K, K_lqr) < 1e-6
    np.testing.assert_allclose(
        np.sort_complex(d.eigenvalues),
        np.sort_complex(np.linalg.eigvals(d.Ae - d.Be @ K_lqr)),
        atol=1e-6,
    )


def test_omega_psi_equal_the_sums_of_eq37_38(plant_d01):
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    d = design_dmpc(A, B, C, r_w=DEFAULT_R_W, **PAPER)
    A_l, L0 = laguerre_network(0.5, 5)
    Omega, Psi, L0T = naive_omega_psi(d.Ae, d.Be, d.Ce, [A_l], [L0], 120, [DEFAULT_R_W])
    assert rel(d.Omega, Omega) < 1e-10
    assert rel(d.Psi, Psi) < 1e-10
    K = L0T @ np.linalg.solve(Omega, Psi)
    assert rel(d.K, K) < 1e-10
    np.testing.assert_array_equal(d.K, np.hstack([d.Kx, d.Ky]))
    np.testing.assert_allclose(d.A_cl, d.Ae - d.Be @ d.K)


def test_mimo_with_one_network_per_input():
    """Wang ch. 3 MIMO form: (a_i, N_i, r_w_i) per input, block-diagonal L(i)^T."""
    rng = np.random.default_rng(7)
    A = np.diag([0.9, 0.7, 0.5]) + 0.05 * rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    C = rng.normal(size=(2, 3))
    d = design_dmpc(A, B, C, a=[0.3, 0.6], N=[3, 4], Np=40, r_w=[0.2, 0.5])
    nets = [laguerre_network(0.3, 3), laguerre_network(0.6, 4)]
    Omega, Psi, L0T = naive_omega_psi(
        d.Ae, d.Be, d.Ce, [n[0] for n in nets], [n[1] for n in nets], 40, [0.2, 0.5]
    )
    assert d.K.shape == (2, 5) and d.N_total == 7
    assert rel(d.Omega, Omega) < 1e-10 and rel(d.Psi, Psi) < 1e-10
    assert rel(d.K, L0T @ np.linalg.solve(Omega, Psi)) < 1e-10
    np.testing.assert_allclose(d.dc_gain(), np.eye(2), atol=1e-9)
    assert d.a_i == (0.3, 0.6)
    with pytest.raises(DesignError, match="a_i"):
        _ = d.a
    assert d.laguerre_matrices(3).shape == (3, 2, 7)


# ----------------------------------------------------------------- the paper's design
def paper_design_by_hand(plant_d01):
    """The paper's design (a = 0.5, N = 5, Np = 120) from the ZOH plant, independent of the
    package: Wang's augmented model typed in, Omega and Psi by Eq. 35-38 literally, the gain
    K = L(0)^T Omega^-1 Psi and the closed loop A_e - B_e K."""
    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    n = A.shape[0]
    Ae = np.block([[A, np.zeros((n, 1))], [C @ A, np.eye(1)]])
    Be = np.vstack([B, C @ B])
    Ce = np.hstack([np.zeros((1, n)), np.eye(1)])
    A_l, L0 = laguerre_network(PAPER["a"], PAPER["N"])
    Omega, Psi, L0T = naive_omega_psi(Ae, Be, Ce, [A_l], [L0], PAPER["Np"], [DEFAULT_R_W])
    K = L0T @ np.linalg.solve(Omega, Psi)
    return Ae, Be, Ce, Omega, K


def test_paper_design_is_stable_offset_free_and_inside_valve(paper_design, plant, plant_d01):
    d = paper_design
    assert (d.a, d.N, d.Np, d.r_w, d.dt) == (0.5, 5, 120, DEFAULT_R_W, 0.1)
    assert d.K.shape == (1, 6)
    Ae, Be, Ce, Omega, K = paper_design_by_hand(plant_d01)
    # Omega (cond 119) and the 6x6 eigenvalues carry ~1e-13 relative rounding; 1e-9 headroom
    rho = np.max(np.abs(np.linalg.eigvals(Ae - Be @ K)))
    assert d.spectral_radius == pytest.approx(rho, rel=1e-9)
    assert rho == PAPER_DMPC_SPECTRAL_RADIUS.approx() and rho < 1.0  # docs: 0.940043
    rev = design_checks(d, 0.5, 4.0)
    assert rev.ok
    assert abs(rev.dc_gain - 1.0) < 1e-9
    w = np.linalg.eigvalsh(Omega)
    assert rev.omega_condition == pytest.approx(w[-1] / w[0], rel=1e-9)
    assert rev.omega_condition == PAPER_DMPC_OMEGA_CONDITION.approx()  # docs: 119.1
    # the step 0.5 t -> 4 t on the ZOH plant by hand: bumpless from the equilibrium of
    # 0.5 t, Delta u = -K [Delta x; y - r], 1200 samples (the review's default length)
    u = plant.voltage_for_load(0.5)
    x = np.linalg.solve(np.eye(5) - plant_d01.A, plant_d01.B[:, 0] * u)
    x_prev, y_off = x.copy(), d.y_offset
    us = []
    for _ in range(max(10 * PAPER["Np"], 200)):
        e = float(plant_d01.C[0] @ x) + y_off - 4.0
        u = u - float(K[0] @ np.r_[x - x_prev, e])
        us.append(u)
        x_prev, x = x, plant_d01.A @ x + plant_d01.B[:, 0] * u
    # a stable linear recursion: the two loops agree to rounding (~1e-13 V); 1e-9 V bound
    assert rev.u_peak == pytest.approx(max(us), abs=1e-9)
    assert rev.u_low == pytest.approx(min(us), abs=1e-9)
    assert rev.u_peak == PAPER_DMPC_U_PEAK_V.approx()  # docs: 12.23 V
    assert 0.0 <= rev.u_low and rev.u_peak <= 24.0
    buf = io.StringIO()
    design_review(d, file=buf)
    text = buf.getvalue()
    assert f"spectral radius {rho:.6f}" in text and "FAIL" not in text


def test_review_flags_a_design_outside_the_valve(plant):
    """Wang/issue 4's example: dt = 0.01 s, r_w = 1e-3 asks for far more than 24 V."""
    d = design_for_plant(plant, dt=0.01, r_w=1e-3)
    rev = design_checks(d, 0.5, 4.0)
    assert rev.stable and rev.offset_free
    assert rev.u_peak > 40.0 and rev.u_low < 0.0
    assert not rev.within_valve_range and not rev.ok
    assert "FAIL" in str(rev)


def test_closed_loop_on_plant_is_offset_free_with_disturbance(plant, plant_d01, paper_design):
    """Controller object on the ZOH plant with the pump term and a force disturbance."""
    ctrl = DMPCController(paper_design)
    A, B, E, C = plant_d01.A, plant_d01.B[:, 0], plant_d01.E, plant_d01.C[0]
    u0 = plant.voltage_for_load(0.5)
    x = plant.steady_state(u0)
    ctrl.reset(Measurement(0.0, x, float(C @ x)), u0)
    d_nom = plant.nominal_disturbance
    ys, us = [], []
    for k in range(600):
        d = d_nom + (np.array([0.0, 2000.0]) if k >= 300 else 0.0)
        y = float(C @ x)
        u = ctrl.step(x, y, 4.0)
        ys.append(y)
        us.append(u)
        x = A @ x + B * u + E @ d
    assert abs(ys[299] - 4.0) < 1e-6 and abs(ys[-1] - 4.0) < 1e-6
    assert us[299] == pytest.approx(plant.voltage_for_load(4.0), abs=1e-5)
    assert max(us) < 24.0 and min(us) >= 0.0


def test_controller_matches_design_step_response(paper_design, plant):
    resp = step_response(paper_design, 0.5, 4.0, n_samples=100)
    ctrl = DMPCController(paper_design)
    A, B, C = paper_design.Ad, paper_design.Bd[:, 0], paper_design.Cd[0]
    u0 = paper_design.equilibrium_input(0.5)[0]
    assert u0 == pytest.approx(plant.voltage_for_load(0.5), rel=1e-9)
    x = np.linalg.solve(np.eye(5) - A, B * u0)
    ctrl.reset(Measurement(0.0, x, 0.0), u0)
    for k in range(100):
        y = float(C @ x) + paper_design.y_offset
        u = ctrl.step(x, y, 4.0)
        assert u == pytest.approx(resp.u[k], abs=1e-9)
        x = A @ x + B * u


# ----------------------------------------------------------------- controller behaviour
def test_bumpless_start_and_protocol(paper_design, plant):
    ctrl = DMPCController(paper_design)
    assert (ctrl.name, ctrl.feedback, ctrl.dt) == ("dmpc", "state", 0.1)
    loop = as_loop_controller(ctrl)
    u0 = plant.voltage_for_load(2.0)
    x = plant.steady_state(u0)
    y = plant.output("load_t", x)
    loop.reset(Measurement(0.0, x, y), u0)
    assert loop.step(Measurement(0.1, x, y), y) == pytest.approx(u0, abs=1e-12)
    tele = loop.telemetry()
    assert set(tele) == {"du", "u_unclamped", "clamped", "input_ok", "y_error",
                         "bad_samples", "sensor_fault", "r_limited"}  # fmt: skip
    assert all(isinstance(v, float) and math.isfinite(v) for v in tele.values())


@pytest.mark.parametrize("bad", ["x", "y", "r", "shape"])
def test_non_finite_input_holds_previous_u(paper_design, plant, bad):
    ctrl = DMPCController(paper_design)
    x = plant.steady_state(3.0)
    ctrl.reset(Measurement(0.0, x, 1.0), 3.0)
    u1 = ctrl.step(x, 1.0, 2.0)
    args = {"x": x.copy(), "y": 1.0, "r": 2.0}
    if bad == "x":
        args["x"][2] = np.nan
    elif bad == "y":
        args["y"] = np.inf
    elif bad == "r":
        args["r"] = np.nan
    else:
        args["x"] = x[:3]
    u2 = ctrl.step(args["x"], args["y"], args["r"])
    assert u2 == u1 and ctrl.telemetry()["input_ok"] == 0.0  # exact: u(k-1) held
    # last valid x_m(k-1) is kept: the next clean step equals a fresh controller's, bit for
    # bit (the same arithmetic on the same u(k-1), x_m(k-1) and K; no solver involved)
    fresh = DMPCController(paper_design)
    fresh.reset(Measurement(0.0, x, 1.0), u1)
    assert ctrl.step(x, 1.1, 2.0) == fresh.step(x, 1.1, 2.0)


def test_clamp_option(plant):
    d = design_for_plant(plant, dt=0.01, r_w=1e-3)
    free, clamped = DMPCController(d), DMPCController(d, clamp=True)
    x = plant.steady_state(plant.voltage_for_load(0.5))
    for c in (free, clamped):
        c.reset(Measurement(0.0, x, 0.5), plant.voltage_for_load(0.5))
    u_free = free.step(x, 0.5, 4.0)
    u_cl = clamped.step(x, 0.5, 4.0)
    assert u_free > 24.0 and u_cl == 24.0  # exact: the clamp returns the literal bound
    assert clamped.telemetry()["clamped"] == 1.0 and clamped.u_prev[0] == 24.0
    assert free.telemetry()["clamped"] == 0.0


# ----------------------------------------------------------------- settings errors
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"r_w": 0.0}, "r_w"),
        ({"r_w": -1.0}, "r_w"),
        ({"r_w": float("nan")}, "r_w"),
        ({"Np": 0}, "Np"),
        ({"a": 1.0}, "0 <= a < 1"),
        ({"N": 0}, "N"),
        ({"a": [0.5, 0.5]}, "one per input"),
        ({"dt": -0.1}, "dt"),
    ],
)
def test_bad_design_settings_raise(plant_d01, kwargs, match):
    args = {"r_w": 1.0, **PAPER, **kwargs}
    with pytest.raises(DesignError, match=match):
        design_dmpc(plant_d01.A, plant_d01.B, plant_d01.C, **args)


def test_bad_shapes_raise(plant_d01):
    with pytest.raises(DesignError, match=r"expected \(5, n_u\)"):
        design_dmpc(plant_d01.A, np.ones((4, 1)), plant_d01.C, r_w=1.0, **PAPER)
    with pytest.raises(DesignError, match="square"):
        design_dmpc(np.ones((2, 3)), plant_d01.B, plant_d01.C, r_w=1.0, **PAPER)
    A = np.array(plant_d01.A)
    A[0, 0] = np.nan
    with pytest.raises(DesignError, match="NaN"):
        design_dmpc(A, plant_d01.B, plant_d01.C, r_w=1.0, **PAPER)


def test_controller_settings_raise(plant_d01, paper_design):
    no_dt = design_dmpc(plant_d01.A, plant_d01.B, plant_d01.C, r_w=1.0, **PAPER)
    with pytest.raises(SettingsError, match="dt"):
        DMPCController(no_dt)
    with pytest.raises(SettingsError, match="u_min"):
        DMPCController(paper_design, u_min=24.0, u_max=0.0)
    ctrl = DMPCController(paper_design)
    with pytest.raises(SettingsError, match="u0"):
        ctrl.reset(None, float("nan"))


def test_design_is_frozen(paper_design):
    with pytest.raises(ValueError):
        paper_design.K[0, 0] = 1.0
    with pytest.raises(AttributeError):
        paper_design.Np = 3


def test_closed_loop_has_the_poles_of_eq_40(paper_design):
    """closed_loop() in plant coordinates [x_m(k); x_m(k-1); u(k-1)]: its n_e largest
    poles are those of A_e - B_e K (Eq. 40), the other n are at zero.  1e-7: the zero
    poles form a Jordan block, whose computed values scatter as eps**(1/2) ~ 1e-8."""
    d = paper_design
    cl = d.closed_loop()
    assert cl.A.shape == (11, 11) and cl.n_outputs == 2
    ev = np.linalg.eigvals(cl.A)
    ev = ev[np.argsort(-np.abs(ev))]
    want = d.eigenvalues[np.argsort(-np.abs(d.eigenvalues))]
    np.testing.assert_allclose(np.sort(np.abs(ev[:6])), np.sort(np.abs(want)), atol=1e-7)
    assert np.all(np.abs(ev[6:]) < 1e-7)
    law = d.law()
    assert law.input_names[-1] == "u_applied[0]" and law.n_states == 6
    # the law: u = u(k-1) - Kx (x - x_prev) - Ky (y - r), checked at a random point
    rng = np.random.default_rng(1)
    xp, x, up, y, r = rng.normal(size=5), rng.normal(size=5), 2.0, 0.3, 1.1
    u = law.C @ np.r_[xp, up] + law.D @ np.r_[x, y, r, 0.0]
    want_u = up - d.Kx[0] @ (x - xp) - d.Ky[0, 0] * (y - r)
    assert u[0] == pytest.approx(want_u, rel=1e-12)  # same sum in another order
