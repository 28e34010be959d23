"""Build infrastructure of pavedesign.codegen and the generated ZOH plant step."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from pavedesign.codegen.build import (
    CFLAGS,
    compile_command,
    compile_executable,
    compile_shared,
    find_compiler,
)
from pavedesign.codegen.ctypes_api import CPlant
from pavedesign.codegen.plant import generate_plant, plant_functions
from pavedesign.codegen.source import c_double, generate_casadi, read_template, render
from pavedesign.errors import CodegenError, DesignError

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def plant_lib(c_compiler, tmp_path_factory, plant, plant_d01):
    """The generated plant, compiled once for this module with the issue's flags."""
    out = tmp_path_factory.mktemp("plant")
    mod = generate_plant(plant_d01, out, d_nominal=plant.nominal_disturbance)
    lib = compile_shared([mod.source], out / "libpave_plant.so")
    return mod, CPlant(lib)


def test_flags_are_the_issue_contract():
    assert CFLAGS == (
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-ffp-contract=off",
        "-O2",
    )
    cmd = compile_command(["a.c", "b.c"], "lib.so", shared=True, cc="gcc")
    assert cmd[: len(CFLAGS) + 1] == ["gcc", *CFLAGS]
    assert "-shared" in cmd and "-fPIC" in cmd and cmd[-1] == "-lm"


def test_missing_compiler_is_a_clear_error():
    with pytest.raises(CodegenError, match="no-such-cc-4711.*not found"):
        find_compiler("no-such-cc-4711")


@pytest.mark.usefixtures("c_compiler")
def test_compile_failure_names_the_compiler_output(tmp_path):
    bad = tmp_path / "bad.c"
    bad.write_text("int f(int x) { int unused; return x; }\n", encoding="utf-8")
    with pytest.raises(CodegenError, match="compilation failed") as info:
        compile_shared([bad], tmp_path / "bad.so")
    msg = str(info.value)
    assert "unused" in msg and "-Werror" in msg and "bad.c" in msg


def test_templates_fill_or_fail():
    assert "${CASADI_FILE}" in read_template("casadi_include.c.tmpl")
    text = render("casadi_include.c.tmpl", CASADI_FILE="x_casadi.c", CASADI_REAL="double")
    assert '#include "x_casadi.c"' in text and "$" not in text
    assert "#define PAVE_REAL_IS_double 1" in text  # the casadi_real guard (issue 20)
    with pytest.raises(CodegenError, match="CASADI_FILE"):
        render("casadi_include.c.tmpl", CASADI_REAL="double")
    with pytest.raises(CodegenError, match="missing"):
        read_template("no_such_template.tmpl")


def test_c_double_round_trips_and_rejects_nan():
    for v in (0.1, 1 / 3, -4535.99999, 1e-300, 7.87e7):
        assert float(c_double(v)) == v
    with pytest.raises(CodegenError, match="non-finite"):
        c_double(float("nan"))


def test_plant_rejects_a_continuous_model(plant_load_t):
    with pytest.raises(DesignError, match="continuous"):
        plant_functions(plant_load_t)


def test_casadi_sizes_are_recorded(tmp_path, plant_d01):
    step, output = plant_functions(plant_d01)
    cas = generate_casadi([step, output], tmp_path, "p_casadi")
    entry = cas.entries[step.name()]
    assert entry.sz_arg >= 3 and entry.sz_res >= 1
    assert entry.sz_w >= max(1, step.sz_w())
    assert cas.path.read_text(encoding="utf-8").count("malloc") == 0


def test_generated_plant_matches_the_zoh_model(plant_lib, plant, plant_d01):
    """1e4 random states, inputs and disturbances: C equals Ad x + Bd u + Ed d.

    Random states of mixed sign cancel, so the error is measured against the size of
    the terms summed, ``|Ad||x| + |Bd||u| + |Ed||d|`` (the scale of a rounding error).
    """
    _, cplant = plant_lib
    rng = np.random.default_rng(7)
    scale = np.abs(plant.steady_state(24.0)) + 1e-3
    worst = 0.0
    for _ in range(10_000):
        x = rng.normal(size=5) * scale
        u = rng.uniform(-5, 30)
        d = plant.nominal_disturbance * rng.uniform(0.5, 1.5) + [0.0, rng.normal() * 1e4]
        ref = plant_d01.A @ x + plant_d01.B[:, 0] * u + plant_d01.E @ d
        got = cplant.step(x, u, d)
        size = np.abs(plant_d01.A) @ np.abs(x) + np.abs(plant_d01.B[:, 0] * u)
        size = size + np.abs(plant_d01.E) @ np.abs(d)
        worst = max(worst, float(np.max(np.abs(got - ref) / size)))
        assert cplant.output(x) == pytest.approx(float(plant_d01.C[0] @ x), rel=1e-13)
    assert worst <= 1e-14


def test_plant_step_may_work_in_place(plant_lib, plant, plant_d01):
    """x_next may alias x (the wrapper copies through a temporary)."""
    mod, cplant = plant_lib
    x = plant.steady_state(12.0)
    expected = plant_d01.A @ x + plant_d01.B[:, 0] * 13.0 + plant_d01.E @ plant.nominal_disturbance
    from pavedesign.codegen.ctypes_api import _ptr

    xa = x.copy()
    d = plant.nominal_disturbance.copy()
    cplant.lib.pave_plant_step(_ptr(xa), 13.0, _ptr(d), _ptr(xa))
    np.testing.assert_allclose(xa, expected, rtol=1e-13)


def test_plant_header_is_a_clean_c99_api(plant_lib, tmp_path):
    """A C client that sees only pave_plant.h builds and reaches the steady state."""
    mod, _ = plant_lib
    client = tmp_path / "client.c"
    client.write_text(
        '#include <stdio.h>\n#include "pave_plant.h"\n'
        "int main(void) {\n"
        "  double x[PAVE_PLANT_NX] = {0};\n  int k;\n"
        "  for (k = 0; k < 2000; ++k) pave_plant_step(x, 12.0, pave_plant_d_nominal, x);\n"
        '  printf("%.12g\\n", pave_plant_output(x));\n  return 0;\n}\n',
        encoding="utf-8",
    )
    exe = compile_executable(
        [client, mod.source], tmp_path / "client", include_dirs=[mod.header.parent]
    )
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    import pavedesign

    p = pavedesign.load_model()
    assert float(out) == pytest.approx(p.static_load(12.0), rel=1e-6)
