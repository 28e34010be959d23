"""``pavedesign codegen --real float``: single-precision C (issue 20).

Every variant is generated twice, for ``double`` and ``float``, with the same 1e4-sample
closed loop in its ``example_main.c`` (controller and plant in the generated C: in float,
the plant's pressure states of about 1e7 Pa carry float's 1.2e-7 relative rounding too);
the float loop's voltages follow the double loop's.  The float C declares float throughout, does no
arithmetic in double (``-Wdouble-promotion``), and stops at compile time when built with
another ``casadi_real``.
"""

from __future__ import annotations

import io
import subprocess

import numpy as np
import pytest
from conftest import (  # tests/ is on sys.path under pytest
    CDMPC_VARIANT_KW,
    FUZZ_VARIANTS,
    OBS_VARIANT_KW,
)
from test_codegen_dmpc import saturating_scenario

from pavedesign.codegen.build import CFLAGS, compile_executable
from pavedesign.codegen.generate import generate_code
from pavedesign.dmpc import design_for_plant
from pavedesign.dmpc.constrained import ConstrainedDMPC
from pavedesign.errors import CodegenError
from pavedesign.scenarios import Scenario, step_scenario

U_AGREEMENT = 1e-4
"""Issue 20: the float loop's u agrees with the double loop's to 1e-4 relative (here
relative to the largest |u| of the double loop, since u passes through 0 V)."""


def loop_scenario(variant: str) -> Scenario:
    """The 1e4-sample closed loop of ``variant``.

    test_codegen_dmpc's saturating scenario (steps, an unreachable 9 t that holds 24 V,
    -0.5 t that holds 0 V, a ramp, a pump-flow drop and a load disturbance: the clamp and
    the constrained QP are active), except for the MRAC: on it the default MRAC's double
    loop itself diverges (the valve bangs 0/24 V, the load swings by about +-200 t:
    issue 20, "the MRAC never recovers"), and float and double part by 1.5e-2 relative,
    which measures the instability, not the arithmetic; the MRAC gets the paper's step,
    0.5 -> 6 t, over 1000 s.
    """
    if variant == "mrac":
        return step_scenario(0.5, 6.0, 1.0, 1000.0)
    return saturating_scenario()


@pytest.fixture(scope="module")
def loops(tmp_path_factory, plant, c_compiler):
    """Factory: ``make(variant) -> {real: (CodegenResult, t,r,y,u array)}``."""
    done: dict[str, dict] = {}

    def make(variant: str):
        if variant not in done:
            if variant in CDMPC_VARIANT_KW:
                ctrl = ConstrainedDMPC(
                    design_for_plant(plant), 0.0, 24.0, **CDMPC_VARIANT_KW[variant]
                )
            elif variant in OBS_VARIANT_KW:
                ctrl = "dmpc"
            else:
                ctrl = variant
            runs = {}
            for real in ("double", "float"):
                out = tmp_path_factory.mktemp(f"{variant}_{real}")
                res = generate_code(
                    ctrl, out, plant=plant, scenario=loop_scenario(variant), real=real,
                    **OBS_VARIANT_KW.get(variant, {}),
                )  # fmt: skip
                exe = res.build_example(cc=c_compiler)
                text = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
                runs[real] = (res, np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1))
            done[variant] = runs
        return done[variant]

    return make


@pytest.mark.parametrize("variant", FUZZ_VARIANTS)
def test_float_loop_follows_the_double_loop(variant, loops):
    runs = loops(variant)
    d, f = runs["double"][1], runs["float"][1]
    assert d.shape == f.shape and d.shape[0] >= 10_000
    u_d, u_f = d[:, 3], f[:, 3]
    assert np.all(np.isfinite(u_f)) and np.all((u_f >= 0.0) & (u_f <= 24.0))
    rel = float(np.max(np.abs(u_f - u_d)) / np.max(np.abs(u_d)))
    print(f"{variant}: max |u_float - u_double| / max |u_double| = {rel:.2e}")  # -rP
    assert rel <= U_AGREEMENT, rel
    assert float(np.max(np.abs(u_d))) > 10.0  # the loop really moved the valve


@pytest.mark.parametrize("variant", FUZZ_VARIANTS)
def test_float_c_is_single_precision(variant, loops, c_compiler, tmp_path):
    """Float declarations, no float -> double promotion anywhere in the controller (which
    on a single-precision FPU would be a software-double call), and the casadi_real
    guard: compiled with -Dcasadi_real=double it stops with the #error."""
    res = loops(variant)["float"][0]
    module = res.controller.module
    header = module.header.read_text()
    assert f"float {module.name}_step(" in header and "double" not in header.split("*/", 1)[1]
    src = module.source
    compile_executable(
        [src],
        tmp_path / "lib.o",
        include_dirs=[src.parent],
        cc=c_compiler,
        extra_flags=["-Wdouble-promotion", "-c"],
    )
    with pytest.raises(CodegenError, match="casadi_real differs"):
        compile_executable(
            [src], tmp_path / "x.o", include_dirs=[src.parent], cc=c_compiler,
            extra_flags=["-Dcasadi_real=double", "-c"],
        )  # fmt: skip
    assert "-Werror" in CFLAGS  # the promotion check above fails the build


def test_unknown_real_is_refused(tmp_path, plant):
    with pytest.raises(CodegenError, match="real = 'half'.*double"):
        generate_code("pid", tmp_path, plant=plant, real="half")


def test_cli_real_float(tmp_path, capsys, c_compiler):
    """``pavedesign codegen --real float --build``: float API, and the README's command
    says how it was generated."""
    from pavedesign.cli import main

    out = tmp_path / "f"
    assert (
        main(["codegen", "--controller", "pid", "--real", "float", "--out", str(out), "--build"])
        == 0
    )
    assert (
        "float pave_pid_step(pave_pid_state *s, float y, float r);"
        in (out / "pave_pid.h").read_text()
    )
    assert "--real float" in (out / "README.md").read_text()
    assert (out / "example").exists()
