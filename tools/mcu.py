"""Generated C on a microcontroller: cross-compile, text size, stack, software doubles.

:func:`object_report` compiles one generated wrapper to an object file with the
project's strict :data:`~pavedesign.codegen.build.CFLAGS` and a target's flags
(:data:`CORTEX_M4_FLAGS` with ``arm-none-eabi-gcc``; none for the host), and reads
back what an embedded integrator checks: the text size
(``arm-none-eabi-size``), the worst-case stack of the step
(:func:`~pavedesign.codegen.stack.measure_stack`) and the software floating-point
calls left in the object (``arm-none-eabi-nm -u``: ``__aeabi_d*`` and the conversions
to double are emulated on a single-precision FPU such as the Cortex-M4F's).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pavedesign.codegen.build import find_compiler
from pavedesign.codegen.stack import StackUsage, measure_stack
from pavedesign.errors import CodegenError

__all__ = [
    "ARM_CC",
    "CORTEX_M4_FLAGS",
    "ObjectReport",
    "find_arm_compiler",
    "object_report",
    "soft_double_calls",
]

ARM_CC = "arm-none-eabi-gcc"
"""The bare-metal ARM cross-compiler (Debian package ``gcc-arm-none-eabi``)."""

CORTEX_M4_FLAGS: tuple[str, ...] = (
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=hard",
    "-mfpu=fpv4-sp-d16",
)
"""A Cortex-M4F with its single-precision FPU and the hard-float calling convention."""


def find_arm_compiler() -> str:
    """The path of :data:`ARM_CC`.

    Raises
    ------
    CodegenError
        When it is not installed; the message names the Debian packages.
    """
    found = shutil.which(ARM_CC)
    if found is None:
        raise CodegenError(
            f"{ARM_CC} was not found on PATH; install it with "
            "'apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi' (.ci/run does)"
        )
    return found


def soft_double_calls(symbols: tuple[str, ...]) -> tuple[str, ...]:
    """The symbols of the ARM run-time ABI's software double arithmetic among ``symbols``:
    ``__aeabi_d*`` (add, mul, div, compare, ...) and the conversions to double
    (``__aeabi_f2d``, ``__aeabi_i2d``, ``__aeabi_ui2d``, ``__aeabi_l2d``, ``__aeabi_ul2d``)."""
    to_double = ("__aeabi_f2d", "__aeabi_i2d", "__aeabi_ui2d", "__aeabi_l2d", "__aeabi_ul2d")
    return tuple(s for s in symbols if s.startswith("__aeabi_d") or s in to_double)


@dataclass(frozen=True)
class ObjectReport:
    """One generated wrapper compiled for one target.

    Attributes
    ----------
    target
        ``"x86-64"``, ``"cortex-m4"`` ... (the label given).
    text, data, bss
        Section sizes of the object in bytes (``size``, Berkeley format).
    stack
        The worst-case stack of the entry point (:class:`~pavedesign.codegen.stack.StackUsage`).
    undefined
        The symbols the object needs from libraries (``nm -u``).
    """

    target: str
    text: int
    data: int
    bss: int
    stack: StackUsage
    undefined: tuple[str, ...]

    @property
    def soft_double(self) -> tuple[str, ...]:
        """The software-double calls among :attr:`undefined` (:func:`soft_double_calls`)."""
        return soft_double_calls(self.undefined)


def _tool(cc: str, name: str) -> str:
    """The binutils program ``name`` next to the compiler ``cc`` (``arm-none-eabi-size``)."""
    stem = Path(cc).name
    prefix = stem[: -len("gcc")] if stem.endswith("gcc") else ""
    found = shutil.which(prefix + name)
    if found is None:
        raise CodegenError(f"{prefix + name} was not found on PATH; install binutils for {cc}")
    return found


def _run(cmd: list[str]) -> str:
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as e:
        raise CodegenError(f"could not run {cmd[0]!r}: {e}") from e
    if proc.returncode != 0:
        raise CodegenError(f"{' '.join(cmd)} failed: {(proc.stdout + proc.stderr).strip()}")
    return proc.stdout


def object_report(
    source: str | Path,
    entry: str,
    *,
    target: str = "host",
    cc: str | None = None,
    extra_flags: tuple[str, ...] = (),
) -> ObjectReport:
    """Compile ``source`` to an object for a target and report its size, stack and calls.

    Parameters
    ----------
    source
        A generated wrapper (``pave_cdmpc.c``; it includes its CasADi file).
    entry
        The step function whose stack is measured (``pave_cdmpc_step``).
    target
        A label for the report.
    cc
        The compiler (``arm-none-eabi-gcc`` for a Cortex-M; default the host's, as
        :func:`~pavedesign.codegen.build.find_compiler`).
    extra_flags
        Target flags after the strict ``CFLAGS`` (:data:`CORTEX_M4_FLAGS`).

    Raises
    ------
    CodegenError
        When a tool is missing or fails (the message says which).
    """
    compiler = find_compiler(cc)
    src = Path(source)
    with tempfile.TemporaryDirectory(prefix="pave_mcu_") as tmp:
        obj = Path(tmp) / (src.stem + ".o")
        stack = measure_stack(src, entry, cc=compiler, extra_flags=extra_flags, object_path=obj)
        fields = _run([_tool(compiler, "size"), str(obj)]).splitlines()[-1].split()
        undefined = tuple(
            line.split()[-1]
            for line in _run([_tool(compiler, "nm"), "-u", str(obj)]).splitlines()
            if line.strip()
        )
    return ObjectReport(target, int(fields[0]), int(fields[1]), int(fields[2]), stack, undefined)
