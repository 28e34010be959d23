"""design_constrained / ConstrainedSettings: the constrained DMPC's QP as data, no solver.

The references are independent of the row assembly: the input rows against the Laguerre
recursion L(i+1) = A_l L(i) summed by hand, the output rows against a forward simulation
of the augmented model, the free optimum against the stationarity Omega eta + Psi x = 0.
"""

import math
import subprocess
import sys

import numpy as np
import pytest

from pavedesign.dmpc.constrained_design import ConstrainedSettings, design_constrained
from pavedesign.errors import SettingsError

# Tolerance of the comparisons below: the same sums in another order (matrix products of
# 5-20 terms of size <= 1e7 * gains); 1e-9 relative is far above rounding, far below any
# wrong row (a missing term changes a row by its own size).
REL = 1e-9


def sample(d, rng):
    """A random parameter vector p1 = [x_e; u_prev; r; 1] and a random z (eta; slack)."""
    x_e = rng.standard_normal(d.n_e) * np.r_[np.full(d.n_x, 1e3), 1.0]
    return np.r_[x_e, rng.uniform(0, 24), rng.uniform(0, 8), 1.0]


def close(a, b):
    scale = 1.0 + max(np.max(np.abs(a)), np.max(np.abs(b)))
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) <= REL * scale


@pytest.mark.parametrize("key", ["paper", "fast"])
def test_rows_against_the_laguerre_recursion_and_the_augmented_model(dmpc_designs, key):
    d = dmpc_designs[key]
    w, Ny, y_max, y_min = 7, 4, 4.05, 0.2
    s = ConstrainedSettings(
        window=w, du_min=-0.5, du_max=0.3, y_min=y_min, y_max=y_max, y_window=Ny
    )
    qp = design_constrained(d, s)
    Nt = d.N_total
    assert (qp.n_var, qp.n_con, qp.n_eta, qp.soft) == (Nt + 1, 2 * w + 2 * Ny + 1, Nt, True)
    rng = np.random.default_rng(0)
    A_l, L0 = np.asarray(d.A_l), np.asarray(d.L0)
    for _ in range(5):
        p1 = sample(d, rng)
        x_e, u_prev, r = p1[: d.n_e], p1[d.n_e], p1[d.n_e + 1]
        eta, slack = rng.standard_normal(Nt), 0.7
        z = np.r_[eta, slack]
        q, lo, hi = qp.data(p1)
        Az = qp.A @ z
        # Laguerre increments du(i) = L(i)^T eta with L(i+1) = A_l L(i)
        Li, du = L0.copy(), []
        for _i in range(max(w, Ny)):
            du.append(float(Li @ eta))
            Li = A_l @ Li
        u_pred = u_prev + np.cumsum(du[:w])
        assert close(Az[:w] + u_prev, u_pred)  # input window rows: cumulative increments
        assert close(lo[:w], 0.0 - u_prev) and close(hi[:w], 24.0 - u_prev)
        assert close(Az[w : 2 * w], du[:w])  # rate rows
        assert np.all(lo[w : 2 * w] == -0.5) and np.all(hi[w : 2 * w] == 0.3)
        # output rows: y(k+m) = r + e(k+m) of the augmented model driven by du
        xa, y_pred = x_e.copy(), []
        for i in range(Ny):
            xa = d.Ae @ xa + d.Be[:, 0] * du[i]
            y_pred.append(r + float(d.Ce[0] @ xa))
        o = 2 * w
        # y_max rows: g eta - s <= y_max - r - h x  <=>  y_pred - s <= y_max
        assert close(Az[o : o + Ny] - hi[o : o + Ny], np.array(y_pred) - slack - y_max)
        assert np.all(lo[o : o + Ny] == -1e30)
        assert close(
            Az[o + Ny : o + 2 * Ny] - lo[o + Ny : o + 2 * Ny], np.array(y_pred) + slack - y_min
        )
        assert Az[-1] == slack and lo[-1] == 0.0 and hi[-1] == 1e30  # s >= 0
        # cost: q = [Psi x_e; rho], P = blockdiag(Omega, w_s)
        assert close(q[:Nt], d.Psi @ x_e) and q[Nt] == 1e4
        assert np.array_equal(qp.P[:Nt, :Nt], d.Omega) and qp.P[Nt, Nt] == 1.0


@pytest.mark.parametrize("key", ["paper", "fast"])
def test_free_optimum_margins_and_increment(dmpc_designs, key):
    """z_free is stationary for the QP without rows; margins >= 0 iff it is admissible."""
    d = dmpc_designs[key]
    qp = design_constrained(d, ConstrainedSettings(du_min=-1.0, du_max=1.0))
    rng = np.random.default_rng(1)
    n_in = n_out = 0
    for _ in range(40):
        p1 = sample(d, rng)
        p1[: d.n_e] *= 10.0 ** rng.uniform(-9, 0)  # from tiny errors (admissible) to large
        p1[d.n_e] = 12.0
        q, lo, hi = qp.data(p1)
        z = qp.z_free_map @ p1
        assert close(qp.P @ z + q, 0.0 * z)  # Omega eta* + Psi x_e = 0 (Eq. 36)
        assert close(qp.du_free_map @ p1, qp.du_of_z @ z)  # -K x_e = L(0)^T eta* (Eq. 39)
        assert close(qp.du_of_z @ z, d.L0 @ z[: d.N_total])
        mg = qp.margin_map @ p1
        Az = qp.A @ z
        assert close(mg, np.r_[Az - lo, hi - Az])
        admissible = bool(np.all(lo <= Az) and np.all(Az <= hi))
        n_in += admissible
        n_out += not admissible
        assert (mg.min() >= 0) == admissible
    assert n_in >= 1 and n_out >= 1  # both branches of the skip rule were seen


def test_without_output_limits_there_is_no_slack(dmpc_designs):
    d = dmpc_designs["paper"]
    qp = design_constrained(d, ConstrainedSettings(window=3))
    assert (qp.n_var, qp.n_con, qp.soft, qp.n_param) == (d.N_total, 3, False, d.n_e + 3)
    with pytest.raises(ValueError, match="read-only"):
        qp.A[0, 0] = 1.0


def test_design_needs_no_solver():
    """Building the QP imports neither OSQP nor qpsolvers nor DAQP."""
    code = (
        "import sys\n"
        "from pavedesign.plant import load_model\n"
        "from pavedesign.dmpc import design_for_plant\n"
        "from pavedesign.dmpc.constrained_design import ConstrainedSettings, design_constrained\n"
        "qp = design_constrained(design_for_plant(load_model()), ConstrainedSettings(y_max=5))\n"
        "print(sorted({'osqp', 'qpsolvers', 'daqp'} & set(sys.modules)), qp.n_con)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split()[0] == "[]", out.stdout


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"u_min": 24.0, "u_max": 0.0}, "u_min"),
        ({"u_min": math.nan}, "u_min"),
        ({"u_max": math.inf}, "u_max"),
        ({"window": 0}, "window"),
        ({"y_window": 1.5}, "y_window"),
        ({"du_max": -0.1}, "du_max"),
        ({"y_min": 3.0, "y_max": 2.0}, "y_min"),
        ({"y_min": (1.0, 2.0), "y_max": (3.0, 4.0, 5.0)}, "entries"),
        ({"output_penalty": -1.0}, "output_penalty"),
        ({"slack_weight": 0.0}, "slack_weight"),
        ({"fallback": "panic"}, "fallback"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(SettingsError, match=match):
        ConstrainedSettings(**kwargs)


def test_limits_per_input_must_match_the_design(dmpc_designs):
    with pytest.raises(SettingsError, match="u_min has 2 entries"):
        design_constrained(dmpc_designs["paper"], ConstrainedSettings(u_min=(0.0, 1.0), u_max=24.0))
    with pytest.raises(SettingsError, match="ConstrainedSettings"):
        design_constrained(dmpc_designs["paper"], {"u_min": 0.0})  # type: ignore[arg-type]
