"""Memory safety of the generated C: the fuzz harness of tools/ under ASan/UBSan.

Every generated variant is built with the sanitizers (the first report aborts) and the
harness ``tools/templates/fuzz_main.c`` (not generated, not shipped; its header
lists the input classes: extreme magnitudes 1e-324 .. 1.8e308, NaN, +-inf, denormals,
NULL measurements, reference jumps, random re-inits, two interleaved instances).
"""

from __future__ import annotations

import shutil
from dataclasses import replace

import pytest
from conftest import FUZZ_VARIANTS  # tests/ is on sys.path under pytest

from tools.fuzz import build_fuzz_harness, run_fuzz

STEPS_PER_INSTANCE = 34_000  # A and B interleaved, then A replayed: 102 000 steps
SEED = 20


@pytest.mark.parametrize("variant", FUZZ_VARIANTS)
def test_fuzz_under_sanitizers(variant, sanitized_harness, plant):
    """>= 1e5 steps per variant: no sanitizer report, every voltage finite and inside
    0-24 V, and instance A replayed alone is bit-for-bit A interleaved with B."""
    res, exe = sanitized_harness(variant)
    rep = run_fuzz(exe, plant, steps=STEPS_PER_INSTANCE, seed=SEED)
    assert rep.returncode == 0 and rep.stderr == "", rep.stderr[-3000:]
    assert rep.kind == res.controller.kind
    assert rep.steps == 3 * STEPS_PER_INSTANCE >= 100_000
    assert rep.bad_u == 0
    assert rep.mismatches == 0
    # the inputs really were hostile: 5 % + 0.2 % of the samples by construction, and a
    # re-init every 1000 samples on average (binomial: 4 % / 60 are > 10 sigma away)
    assert rep.faults > 0.04 * rep.steps, rep
    assert rep.reinits > 60, rep


def test_fuzz_is_deterministic_per_seed(sanitized_harness, plant):
    """The seed fixes the run (a failure can be replayed): same seed, same voltages."""
    _, exe = sanitized_harness("pid")
    a, b = (run_fuzz(exe, plant, steps=2000, seed=s) for s in (7, 7))
    c = run_fuzz(exe, plant, steps=2000, seed=8)
    assert a.checksum == b.checksum and a.checksum != c.checksum


BROKEN_PID = r"""
#include "pave_pid.h"
static double shared;  /* hidden state shared by all instances */
static int calls;
void pave_pid_init(pave_pid_state *s, double y0, double u0) {
  s->I = 0.0; s->D = 0.0; s->y_prev = y0; s->u = u0;
}
double pave_pid_step(pave_pid_state *s, double y, double r) {
  shared = 0.5 * shared + 0.01 * (r - y);
  s->u = 12.0 + shared;
  return (++calls % 5000 == 0) ? 25.0 : (s->u > 0.0 && s->u < 24.0 ? s->u : 12.0);
}
"""


def test_fuzz_harness_detects_shared_state_and_range_violations(sanitized_harness, plant, tmp_path):
    """The checks can fail: a PID with a hidden static variable and an occasional 25 V
    gives mismatches between the interleaved and the replayed run, and bad voltages."""
    res, _ = sanitized_harness("pid")
    shutil.copy(res.plant.header, tmp_path / res.plant.header.name)
    shutil.copy(res.controller.module.header, tmp_path / "pave_pid.h")
    (tmp_path / "pave_pid.c").write_text(BROKEN_PID, encoding="utf-8")
    module = replace(res.controller.module, header=tmp_path / "pave_pid.h",
                     source=tmp_path / "pave_pid.c")  # fmt: skip
    fake = replace(res, out_dir=tmp_path, controller=replace(res.controller, module=module))
    rep = run_fuzz(build_fuzz_harness(fake), plant, steps=10_000, seed=SEED)
    # every 5000th of the 3 x 10 000 calls returns 25 V: 6 bad voltages
    assert rep.returncode == 1 and rep.mismatches > 0 and rep.bad_u == 6, rep


@pytest.mark.parametrize("variant", FUZZ_VARIANTS)
def test_other_casadi_real_stops_at_compile_time(variant, sanitized_harness, tmp_path):
    """Issue 20: -Dcasadi_real=float once compiled (14 pointer warnings without -Werror)
    and printed u = 0 at every step.  Every generated wrapper (controller and plant) now
    stops with an #error naming the type it was generated for; -Dcasadi_real=double,
    the generated type, still compiles."""
    from pavedesign.codegen.build import compile_shared
    from pavedesign.errors import CodegenError

    res, _ = sanitized_harness(variant)
    for module in (res.controller.module, res.plant):
        with pytest.raises(CodegenError, match=r"#error.*casadi_real differs from the type "
                           r"this C was generated for \(double\)"):  # fmt: skip
            compile_shared([module.source], tmp_path / "float.so",
                           extra_flags=["-Dcasadi_real=float", "-O0"])  # fmt: skip
    compile_shared([res.plant.source], tmp_path / "double.so", extra_flags=["-Dcasadi_real=double"])
