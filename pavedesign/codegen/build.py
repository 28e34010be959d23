"""Find a C compiler and build generated code with the project's strict flags.

Every generated file must compile with :data:`CFLAGS`:
``-std=c99 -Wall -Wextra -Werror -pedantic -ffp-contract=off -O2``.
``-ffp-contract=off`` forbids fused multiply-adds, so the C code rounds exactly as
the Python controller does; ``-Werror`` makes every warning a failure.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from ..errors import CodegenError

__all__ = [
    "CFLAGS",
    "LIBS",
    "compile_command",
    "compile_executable",
    "compile_shared",
    "find_compiler",
    "format_command",
]


CFLAGS: tuple[str, ...] = (
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-ffp-contract=off",
    "-O2",
)
"""The compiler flags every generated file is built and tested with."""

LIBS: tuple[str, ...] = ("-lm",)
"""Libraries to link (``fmin``/``fmax``/``isfinite`` come from libm)."""

_CANDIDATES = ("gcc", "cc", "clang")


def find_compiler(cc: str | None = None) -> str:
    """Return the path of a C compiler that understands the GCC flags.

    Parameters
    ----------
    cc
        Compiler to use (name or path).  Default: the ``CC`` environment variable,
        else the first of ``gcc``, ``cc``, ``clang`` found on ``PATH``.

    Raises
    ------
    CodegenError
        When no compiler is found; the message says what was looked for.
    """
    wanted = cc or os.environ.get("CC")
    if wanted:
        found = shutil.which(wanted)
        if found is None:
            raise CodegenError(
                f"C compiler {wanted!r} (from {'cc=' if cc else 'CC='}) was not found on PATH; "
                "install gcc or point CC at a C99 compiler"
            )
        return found
    for name in _CANDIDATES:
        found = shutil.which(name)
        if found is not None:
            return found
    raise CodegenError(
        f"no C compiler found on PATH (looked for {', '.join(_CANDIDATES)}); "
        "install gcc (apt-get install gcc) or set CC"
    )


def compile_command(
    sources: Sequence[str | Path],
    output: str | Path,
    *,
    shared: bool = False,
    include_dirs: Sequence[str | Path] = (),
    cc: str = "gcc",
    extra_flags: Sequence[str] = (),
) -> list[str]:
    """The compiler command line for ``sources`` -> ``output`` (not run).

    Parameters
    ----------
    sources
        C files to compile and link.
    output
        Executable or shared library to write.
    shared
        Build a shared library (``-fPIC -shared``) for ctypes instead of an executable.
    include_dirs
        Extra ``-I`` directories.
    cc
        Compiler name or path.
    extra_flags
        Flags appended after :data:`CFLAGS` (for instance ``-DPAVE_BENCH``).
    """
    cmd = [cc, *CFLAGS, *extra_flags]
    if shared:
        cmd += ["-fPIC", "-shared"]
    cmd += [f"-I{d}" for d in include_dirs]
    cmd += [str(s) for s in sources]
    cmd += ["-o", str(output), *LIBS]
    return cmd


def format_command(cmd: Sequence[str]) -> str:
    """A command as one shell line."""
    return shlex.join(list(cmd))


def _compile(
    sources: Sequence[str | Path],
    output: str | Path,
    *,
    shared: bool,
    include_dirs: Sequence[str | Path],
    cc: str | None,
    extra_flags: Sequence[str],
) -> Path:
    """Find the compiler, run :func:`compile_command` and return ``output`` as a path."""
    out = Path(output)
    cmd = compile_command(
        sources,
        out,
        shared=shared,
        include_dirs=include_dirs,
        cc=find_compiler(cc),
        extra_flags=extra_flags,
    )
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as e:
        raise CodegenError(f"could not run the C compiler {cmd[0]!r}: {e}") from e
    if proc.returncode != 0:
        log = (proc.stdout + proc.stderr).strip()
        raise CodegenError(
            f"compilation failed (exit {proc.returncode}):\n  {format_command(cmd)}\n"
            f"compiler output:\n{log}"
        )
    return out


def compile_shared(
    sources: Sequence[str | Path],
    output: str | Path,
    *,
    include_dirs: Sequence[str | Path] = (),
    cc: str | None = None,
    extra_flags: Sequence[str] = (),
) -> Path:
    """Compile ``sources`` with :data:`CFLAGS` into a shared library (for ctypes).

    As :func:`compile_executable` (the same arguments and errors), but linked as a
    shared library; returns the library written.
    """
    return _compile(
        sources, output, shared=True, include_dirs=include_dirs, cc=cc, extra_flags=extra_flags
    )


def compile_executable(
    sources: Sequence[str | Path],
    output: str | Path,
    *,
    include_dirs: Sequence[str | Path] = (),
    cc: str | None = None,
    extra_flags: Sequence[str] = (),
) -> Path:
    """Compile and link ``sources`` with :data:`CFLAGS` into an executable.

    Returns
    -------
    pathlib.Path
        The executable written.

    Raises
    ------
    CodegenError
        When no compiler is found or compilation fails; the message holds the
        command and the compiler's output.
    """
    return _compile(
        sources, output, shared=False, include_dirs=include_dirs, cc=cc, extra_flags=extra_flags
    )
