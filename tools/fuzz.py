"""Memory-safety fuzzing of the generated C.

The harness ``tools/templates/fuzz_main.c`` drives any generated controller (it is not
generated per controller): two interleaved instances in closed
loop with the generated plant, hostile inputs (extreme magnitudes 1e-324 .. 1.8e308,
NaN, +-inf, denormals, a NULL measurement), reference jumps and random re-inits, then a
replay of the first instance alone (its header describes the classes and the checks).
:func:`build_fuzz_harness` compiles it with :data:`~pavedesign.codegen.build.CFLAGS` and
:data:`SANITIZE_FLAGS`; :func:`run_fuzz` runs it.
"""

from __future__ import annotations

import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pavedesign.codegen.build import compile_executable
from pavedesign.codegen.generate import CodegenResult
from pavedesign.errors import CodegenError
from pavedesign.plant import Plant

from .cmain import TEMPLATES

HARNESS = TEMPLATES / "fuzz_main.c"
"""The harness source."""

SANITIZE_FLAGS: tuple[str, ...] = (
    "-fsanitize=address,undefined",
    "-fno-sanitize-recover=all",
    "-fno-omit-frame-pointer",
    "-g",
)
"""Flags added to :data:`~pavedesign.codegen.build.CFLAGS` for the memory-safety tests:
AddressSanitizer and UndefinedBehaviorSanitizer, the first report stops the program with a
nonzero exit."""

_LINE = re.compile(
    r"fuzz (\w+) steps=(\d+) bad_u=(\d+) mismatches=(\d+) faults=(\d+) reinits=(\d+) "
    r"checksum=([0-9a-f]+)"
)


@dataclass(frozen=True)
class FuzzReport:
    """One run of the harness.

    Attributes
    ----------
    kind
        ``"dmpc"``, ``"cdmpc"``, ``"mrac"`` or ``"pid"``.
    steps
        Controller steps in all (instance A and B interleaved, then A replayed: 3x).
    bad_u
        Returned voltages that were non-finite or outside the valve range.
    mismatches
        Steps where A replayed alone differed (bitwise) from A interleaved with B.
    faults, reinits
        Hostile samples and re-inits among the steps.
    checksum
        FNV-style hash of the replayed voltages (the same seed gives the same hash).
    returncode, stderr
        Of the process; a sanitizer report is on ``stderr`` with a nonzero code.
    """

    kind: str
    steps: int
    bad_u: int
    mismatches: int
    faults: int
    reinits: int
    checksum: str
    returncode: int
    stderr: str


def build_fuzz_harness(
    result: CodegenResult,
    output: str | Path | None = None,
    *,
    sanitize: bool = True,
    cc: str | None = None,
) -> Path:
    """Compile the harness against the controller and plant of ``result``.

    Parameters
    ----------
    result
        What :func:`~pavedesign.codegen.generate.generate_code` wrote.
    output
        Executable to write (default ``<out_dir>/fuzz``).
    sanitize
        Add :data:`SANITIZE_FLAGS` (ASan and UBSan, the first
        report aborts) to the project's flags.
    cc
        Compiler (default: :func:`~pavedesign.codegen.build.find_compiler`).

    Returns
    -------
    pathlib.Path
        The executable.
    """
    kind = result.controller.kind
    exe = Path(output) if output is not None else result.out_dir / "fuzz"
    flags = [f"-DPAVE_FUZZ_{kind.upper()}", *(SANITIZE_FLAGS if sanitize else ())]
    return compile_executable(
        [HARNESS, result.controller.module.source, result.plant.source],
        exe,
        include_dirs=[result.out_dir],
        cc=cc,
        extra_flags=flags,
    )


def run_fuzz(
    exe: str | Path,
    plant: Plant,
    *,
    steps: int,
    seed: int,
    u_min: float = 0.0,
    u_max: float = 24.0,
    timeout: float = 600.0,
) -> FuzzReport:
    """Run the harness: ``steps`` samples per instance (``3 * steps`` controller steps).

    Parameters
    ----------
    exe
        From :func:`build_fuzz_harness`.
    plant
        The plant the code was generated for: its equilibria at ``u_min`` and ``u_max``
        (:meth:`~pavedesign.plant.Plant.steady_state`) give the harness plausible states.
    steps, seed
        Samples per instance (>= 1) and the seed of the random streams.
    u_min, u_max
        The valve range of the generated controller (V).
    timeout
        Seconds before the run is stopped.

    Raises
    ------
    CodegenError
        When the harness prints no summary line (a crash or a sanitizer report is
        returned in the report instead when the line is missing: see ``returncode``).
    """
    if steps < 1 or seed < 0:
        raise CodegenError(f"steps = {steps!r} must be >= 1 and seed = {seed!r} >= 0")
    x_lo = np.asarray(plant.steady_state(u_min), dtype=float)
    x_hi = np.asarray(plant.steady_state(u_max), dtype=float)
    args = [str(exe), str(int(steps)), str(int(seed))]
    args += [repr(float(v)) for v in (*x_lo, *x_hi)]
    proc = subprocess.run(args, capture_output=True, text=True, check=False, timeout=timeout)
    m = _LINE.search(proc.stdout)
    if m is None:
        return FuzzReport("?", 0, 0, 0, 0, 0, "", proc.returncode, proc.stderr)
    kind, n, bad, mism, faults, reinits, checksum = m.groups()
    return FuzzReport(
        kind, int(n), int(bad), int(mism), int(faults), int(reinits), checksum,
        proc.returncode, proc.stderr,
    )  # fmt: skip


__all__ = ["HARNESS", "SANITIZE_FLAGS", "FuzzReport", "build_fuzz_harness", "run_fuzz"]
