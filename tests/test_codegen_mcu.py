"""Every generated variant cross-compiled for a Cortex-M4F (tools/mcu.py).

``arm-none-eabi-gcc`` with the strict flags and :data:`CORTEX_M4_FLAGS`; each object's
text size and the step's worst-case stack are recorded (``-rP`` prints them), the stack
is within the 8 kB budget, and the single-precision objects call no software double
arithmetic (``__aeabi_d*``) -- which the double objects do, so the check can see them.
The cross-compiler is part of the CI image (``.ci/run`` installs it and runs with
``CI=true``): there a missing one fails these tests.  On a developer's machine without it
(``pip install ".[test]" && python -m pytest`` needs only Python and pip) they are skipped
with the apt-get line that installs it.
"""

from __future__ import annotations

import os

import pytest
from conftest import FUZZ_VARIANTS  # tests/ is on sys.path under pytest
from test_codegen_stack import STACK_BUDGET

from pavedesign.errors import CodegenError
from tools.mcu import (
    CORTEX_M4_FLAGS,
    find_arm_compiler,
    object_report,
    soft_double_calls,
)


@pytest.fixture(scope="module")
def arm_cc() -> str:
    try:
        return find_arm_compiler()  # raises with the apt-get line when it is missing
    except CodegenError as e:
        if os.environ.get("CI"):  # CI installs it (.ci/run): never skipped there
            raise
        pytest.skip(f"no ARM cross-compiler on this machine (CI always has one): {e}")


def test_soft_double_symbols():
    syms = ("__aeabi_dadd", "__aeabi_f2d", "__aeabi_fadd", "__aeabi_d2f", "sqrtf", "memset")
    assert soft_double_calls(syms) == ("__aeabi_dadd", "__aeabi_f2d", "__aeabi_d2f")


@pytest.mark.parametrize("real", ["double", "float"])
@pytest.mark.parametrize("variant", FUZZ_VARIANTS)
def test_cortex_m4_object(variant, real, generated_variant, arm_cc):
    module = generated_variant(variant, real).controller.module
    rep = object_report(
        module.source, f"{module.name}_step", target="cortex-m4", cc=arm_cc,
        extra_flags=CORTEX_M4_FLAGS,
    )  # fmt: skip
    print(f"{variant} {real} cortex-m4: text {rep.text} B, stack {rep.stack.bytes} B")
    assert rep.text > 0 and rep.stack.path[0] == f"{module.name}_step"
    assert rep.stack.bytes <= STACK_BUDGET, rep.stack
    if real == "float":
        assert rep.soft_double == (), rep.soft_double
    else:  # the M4's FPU has no double: every double operation is a library call
        assert "__aeabi_dmul" in rep.soft_double and "__aeabi_dadd" in rep.soft_double
