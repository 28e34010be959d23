"""Shared test systems, as named factories."""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

import pavedesign
from pavedesign.modelfile import resolve_model_path
from pavedesign.scenarios import Scenario

# pytester: tests/test_ci_skips.py runs small suites; ci_skips: under CI=true a skip fails
pytest_plugins = ("pytester", "ci_skips")

DEFAULT_MODEL_TEXT = resolve_model_path("apt_load_system").read_text(encoding="utf-8")

# The numerical dependencies whose releases can move a result; their versions head every
# test run (and so the CI log), so that a failure caused by a new release is diagnosed there.
NUMERICAL_DEPENDENCIES = (
    "numpy",
    "scipy",
    "casadi",
    "osqp",
    "qpsolvers",
    "daqp",
    "sympy",
    "optuna",
    "matplotlib",
)


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Print the installed version of every numerical dependency before the tests run."""
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return [
        "numerical dependencies: "
        + ", ".join(f"{name} {installed(name)}" for name in NUMERICAL_DEPENDENCIES)
    ]


STANDARD_GRAVITY = 9.80665  # m/s^2, the tonne-force of the load_t output (exact, by definition)


def _eq6_by_hand(P: dict[str, float]):
    """Eq. 6 typed in from the paper (spool voltage sign from Eq. 2): ``(A, B, E)``."""
    import numpy as np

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


def _static_output_by_hand(P: dict[str, float], v: float, output: str = "load_t") -> float:
    """Static output at valve voltage ``v`` and the pump's flow ``Q_B`` (no force), from the
    equilibrium ``0 = A x + B v + E [Q_B, 0]`` of Eq. 6 typed in by hand, solved with numpy,
    and the output definitions of Section II.A (force ``A_2 p`` of one cylinder; total load
    ``n A_2 p``, in kN or in tonne-force)."""
    import numpy as np

    Am, Bm, Em = _eq6_by_hand(P)
    x = np.linalg.solve(Am, -(Bm[:, 0] * v + Em @ np.array([P["Q_B"], 0.0])))
    p = x[4]
    return float(
        {
            "pressure": p,
            "force": P["A_2"] * p,
            "load_kN": P["n_cylinders"] * P["A_2"] * p / 1000.0,
            "load_t": P["n_cylinders"] * P["A_2"] * p / (1000.0 * STANDARD_GRAVITY),
        }[output]
    )


@pytest.fixture(scope="session")
def eq6_by_hand():
    """``eq6_by_hand(params) -> (A, B, E)``: Eq. 6 typed in from the paper, independent of
    the package's CasADi model."""
    return _eq6_by_hand


@pytest.fixture(scope="session")
def static_output_by_hand():
    """``static_output_by_hand(params, v, output="load_t") -> float``: the equilibrium of
    Eq. 6 by hand (numpy), an independent source of the static map."""
    return _static_output_by_hand


@pytest.fixture(scope="session")
def postgres():
    """A throw-away PostgreSQL 15 server on 127.0.0.1 for the session (tests/pg.py)."""
    from pg import postgres_server

    with postgres_server() as server:
        yield server


@pytest.fixture(scope="session")
def plant() -> pavedesign.Plant:
    """The corrected plant of the paper (Table I with the model file's corrections)."""
    return pavedesign.load_model()


@pytest.fixture(scope="session")
def dmpc_designs(plant) -> dict:
    """The paper's Laguerre design (dt = 0.1 s, r_w = 1) and the fast one (dt = 0.01 s,
    r_w = 1e-3) of the constrained-DMPC tests."""
    return {
        "paper": pavedesign.design_for_plant(plant, dt=0.1, r_w=1.0),
        "fast": pavedesign.design_for_plant(plant, dt=0.01, r_w=1e-3),
    }


@pytest.fixture(scope="session")
def plant_printed() -> pavedesign.Plant:
    """The plant with the values and units exactly as printed."""
    return pavedesign.load_model(as_printed=True)


@pytest.fixture(scope="session")
def plant_load_t(plant):
    """Continuous linear model with the total load in tonne-force as output."""
    return plant.linearize("load_t")


@pytest.fixture(scope="session")
def plant_d01(plant_load_t):
    """ZOH model at the paper's default sampling time dt = 0.1 s."""
    return plant_load_t.discretize(0.1, warn=False)


@pytest.fixture()
def model_file(tmp_path: Path) -> Callable[..., Path]:
    """Write a copy of the default model file with textual edits; return its path.

    ``model_file(("old", "new"), ...)`` replaces the first match of each regex ``old``.
    """

    def make(*edits: tuple[str, str]) -> Path:
        text = DEFAULT_MODEL_TEXT
        for old, new in edits:
            text, n = re.subn(old, new, text, count=1, flags=re.S)
            assert n == 1, f"test edit {old!r} matched nothing"
        path = tmp_path / "model.toml"
        path.write_text(text, encoding="utf-8")
        return path

    return make


class IncrementalStateFeedback:
    """Test controller: Delta u = -K [x - x(k-1); y - r], clamped to [u_min, u_max]."""

    feedback = "state"
    name = "incremental"

    def __init__(self, K, dt, u_min=0.0, u_max=24.0):
        import numpy as np

        self.K = np.asarray(K, dtype=float).reshape(-1)
        self.dt = dt
        self.u_min, self.u_max = u_min, u_max

    def reset(self, measurement=None, u0=0.0):
        self.x_prev = None if measurement is None else measurement.x.copy()
        self.u_prev = u0
        self.steps = 0

    def step(self, x_m, y, r):
        n = self.K.size - 1
        du = -self.K[:n] @ (x_m - self.x_prev) - self.K[n] * (y - r)
        u = min(max(self.u_prev + du, self.u_min), self.u_max)
        self.x_prev, self.u_prev = x_m.copy(), u
        self.steps += 1
        return u

    def telemetry(self):
        return {"steps": float(self.steps)}


@pytest.fixture(scope="session")
def incremental_lqr_gain(plant_d01):
    """LQR gain of Wang's augmented model of ``plant_d01`` (Q = Ce^T Ce, R = 1), (1, 6)."""
    import numpy as np
    import scipy.linalg

    A, B, C = plant_d01.A, plant_d01.B, plant_d01.C
    n = A.shape[0]
    Ae = np.block([[A, np.zeros((n, 1))], [C @ A, np.eye(1)]])
    Be = np.vstack([B, C @ B])
    Ce = np.hstack([np.zeros((1, n)), np.eye(1)])
    P = scipy.linalg.solve_discrete_are(Ae, Be, Ce.T @ Ce, np.eye(1))
    return np.linalg.solve(1.0 + Be.T @ P @ Be, Be.T @ P @ Ae)


@pytest.fixture()
def incremental_controller(incremental_lqr_gain):
    """Factory of :class:`IncrementalStateFeedback` at dt = 0.1 s with the LQR gain."""

    def make(K=None, dt=0.1, **kw):
        return IncrementalStateFeedback(incremental_lqr_gain if K is None else K, dt, **kw)

    return make


def saturating_steps(
    levels: list[tuple[float, float]],
    *,
    pump: tuple[float, float],
    force: tuple[float, float],
    duration_s: float,
    description: str,
    ramp: tuple[float, float, float, float] | None = None,
) -> Scenario:
    """The saturation scenario of the generated-code tests: a staircase reference
    ``levels = [(t_i, r_i), ...]`` (with levels the valve cannot reach, 9 t and -0.5 t),
    optionally a ramp ``(t0, t1, r0, slope)``, the pump flow down 0.18 L/s over
    ``pump = (t0, t1)`` and a 2500 N reaction force over ``force = (t0, t1)``."""
    t_lv = np.array([t for t, _ in levels])
    r_lv = np.array([r for _, r in levels])

    def reference(t):
        t = np.asarray(t, dtype=float)
        r = r_lv[np.searchsorted(t_lv, t, side="right") - 1]
        if ramp is not None:
            t0, t1, r0, slope = ramp
            r = np.where((t >= t0) & (t < t1), r0 + slope * (t - t0), r)
        return r.astype(float)

    def disturbance(t):
        t = np.asarray(t, dtype=float)
        out = np.zeros((t.size, 2))
        out[:, 0] = np.where((t >= pump[0]) & (t < pump[1]), -0.18e-3, 0.0)
        out[:, 1] = np.where((t >= force[0]) & (t < force[1]), 2500.0, 0.0)
        return out

    return Scenario("saturating", duration_s, reference, disturbance, description)


@pytest.fixture(scope="session")
def c_compiler() -> str:
    """Path of the C compiler :func:`pavedesign.codegen.build.find_compiler` picks;
    skips the requesting test when the machine has none."""
    from pavedesign.codegen.build import find_compiler
    from pavedesign.errors import CodegenError

    try:
        return find_compiler()
    except CodegenError as e:
        pytest.skip(f"no C compiler: {e}")


@pytest.fixture(scope="session")
def generate_and_compile(tmp_path_factory, plant, c_compiler):
    """Factory: ``make(controller, scenario, dirname) -> (CodegenResult, library)``.

    Runs ``generate_code(controller, ...)`` with ``scenario`` into a fresh temporary
    directory ``dirname`` and compiles the controller's wrapper into
    ``lib<module>.so`` (``libpave_dmpc.so`` ...) for ctypes.
    """
    from pavedesign.codegen.build import compile_shared
    from pavedesign.codegen.generate import generate_code

    def make(controller, scenario, dirname: str):
        out = tmp_path_factory.mktemp(dirname)
        res = generate_code(controller, out, plant=plant, scenario=scenario)
        module = res.controller.module
        return res, compile_shared([module.source], out / f"lib{module.name}.so")

    return make


# The generated variants the memory-safety tests build with the sanitizers (issue 20):
# the three default controllers and two constrained DMPCs.
FUZZ_VARIANTS: tuple[str, ...] = (
    "dmpc", "cdmpc", "cdmpc_rate_hold", "dmpc_obs", "dmpc_obs_constrained", "mrac", "pid",
)  # fmt: skip

# generate_code keywords of the output-feedback variants (issue 15: pave_dmpc_obs)
OBS_VARIANT_KW: dict[str, dict] = {
    "dmpc_obs": {"observer": True},
    "dmpc_obs_constrained": {"observer": True, "constrained": True},
}

# keyword arguments of ConstrainedDMPC per constrained variant (test_codegen_cdmpc's cases)
CDMPC_VARIANT_KW: dict[str, dict] = {
    "cdmpc": {},
    "cdmpc_rate_hold": {"du_min": -3.0, "du_max": 2.0, "fallback": "hold"},
}


@pytest.fixture(scope="session")
def cdmpc_variant_kw() -> dict[str, dict]:
    """The ConstrainedDMPC keyword arguments of the constrained :data:`FUZZ_VARIANTS`."""
    return CDMPC_VARIANT_KW


@pytest.fixture(scope="session")
def sanitized_harness(tmp_path_factory, plant, c_compiler):
    """Factory: ``make(variant) -> (CodegenResult, exe)`` for a name of
    :data:`FUZZ_VARIANTS`: the variant generated for ``plant`` and the fuzz
    harness (``tools/templates/fuzz_main.c``) built against it with
    :data:`tools.fuzz.SANITIZE_FLAGS`; each variant once per session
    (the constrained step takes most of a minute to compile with the sanitizers)."""
    from pavedesign.codegen.generate import generate_code
    from pavedesign.dmpc import design_for_plant
    from pavedesign.dmpc.constrained import ConstrainedDMPC
    from tools.fuzz import build_fuzz_harness

    built: dict[str, tuple] = {}

    def make(variant: str):
        if variant not in built:
            if variant in CDMPC_VARIANT_KW:
                ctrl = ConstrainedDMPC(  # with the plant's plausibility limits, as defaults
                    design_for_plant(plant),
                    0.0,
                    24.0,
                    limits=plant.signal_limits(),
                    **CDMPC_VARIANT_KW[variant],
                )
            elif variant in OBS_VARIANT_KW:
                ctrl = "dmpc"
            else:
                ctrl = variant
            out = tmp_path_factory.mktemp(f"fuzz_{variant}")
            res = generate_code(ctrl, out, plant=plant, **OBS_VARIANT_KW.get(variant, {}))
            built[variant] = (res, build_fuzz_harness(res, cc=c_compiler))
        return built[variant]

    return make


@pytest.fixture(scope="session")
def generated_variant(tmp_path_factory, plant):
    """Factory: ``make(variant, real="double") -> CodegenResult``: a name of
    :data:`FUZZ_VARIANTS` generated for ``plant`` with C type ``real`` (not compiled),
    each once per session."""
    from pavedesign.codegen.generate import generate_code
    from pavedesign.dmpc import design_for_plant
    from pavedesign.dmpc.constrained import ConstrainedDMPC

    made: dict[tuple[str, str], object] = {}

    def make(variant: str, real: str = "double"):
        if (variant, real) not in made:
            if variant in CDMPC_VARIANT_KW:
                ctrl = ConstrainedDMPC(
                    design_for_plant(plant), 0.0, 24.0, **CDMPC_VARIANT_KW[variant]
                )
            elif variant in OBS_VARIANT_KW:
                ctrl = "dmpc"
            else:
                ctrl = variant
            out = tmp_path_factory.mktemp(f"gen_{variant}_{real}")
            made[variant, real] = generate_code(
                ctrl, out, plant=plant, real=real, **OBS_VARIANT_KW.get(variant, {})
            )
        return made[variant, real]

    return make
