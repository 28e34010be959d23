"""``pavedesign codegen``: a controller, the ZOH plant, an example client and a README.

:func:`generate_code` is the function behind the CLI: it writes the generated
controller module (``pave_dmpc``, ``pave_mrac`` or ``pave_pid``), the generated plant
(``pave_plant``), ``example_main.c`` (a closed loop of the two that prints
``t,r,y,u`` as CSV, the same loop as :func:`pavedesign.sim.simulate`) and a
``README.md`` with the one-line build command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import CodegenError
from ..plant import Plant, load_model
from ..scenarios import LoopStart, Scenario, step_scenario
from ..version import __version__
from .binding import ControllerBinding
from .build import CFLAGS, LIBS, compile_executable, format_command
from .plant import GeneratedModule, generate_plant
from .source import (
    c_array,
    c_double,
    check_real,
    float_literals,
    real_values,
    render,
    valve_values,
)

__all__ = [
    "CONTROLLERS",
    "CodegenResult",
    "default_controller",
    "generate_code",
    "generate_controller",
]


CONTROLLERS: tuple[str, ...] = ("dmpc", "mrac", "pid")
"""Controller names accepted by :func:`generate_code` and ``pavedesign codegen``."""


@dataclass(frozen=True)
class CodegenResult:
    """What :func:`generate_code` wrote.

    Attributes
    ----------
    out_dir
        The directory.
    controller
        The generated controller (:class:`~pavedesign.codegen.binding.ControllerBinding`).
    plant
        The generated plant module.
    example, readme
        ``example_main.c`` and ``README.md``.
    build_command
        The one-line gcc command that builds ``example`` (run it in ``out_dir``).
    """

    out_dir: Path
    controller: ControllerBinding
    plant: GeneratedModule
    example: Path
    readme: Path
    build_command: str

    @property
    def files(self) -> tuple[Path, ...]:
        """Every file written."""
        return (*self.controller.module.files, *self.plant.files, self.example, self.readme)

    def build_example(self, output: str | Path | None = None, cc: str | None = None) -> Path:
        """Compile ``example`` with :data:`~pavedesign.codegen.build.CFLAGS`; return its path."""
        exe = Path(output) if output is not None else self.out_dir / "example"
        return compile_executable(
            [self.example, self.controller.module.source, self.plant.source],
            exe,
            include_dirs=[self.out_dir],
            cc=cc,
        )


def _wrap(values: list[str], per_line: int = 4, indent: str = "  ") -> str:
    lines = [", ".join(values[i : i + per_line]) for i in range(0, len(values), per_line)]
    return "{\n" + ",\n".join(indent + line for line in lines) + "}"


def default_controller(
    kind: str, plant: Plant, *, constrained: bool = False, observer: bool = False
) -> Any:
    """The controller ``pavedesign codegen --controller KIND`` generates by default.

    :func:`pavedesign.defaults.default_controller` of ``kind`` (``"dmpc_constrained"``
    for ``dmpc`` with ``constrained=True``), the DMPC with
    ``clamp =`` :data:`pavedesign.defaults.CODEGEN_CLAMP` (the one departure of codegen
    from the defaults, stated there).  ``observer=True`` (``dmpc`` only): the load-only
    output-feedback DMPC ``dmpc_observer`` of the defaults; with ``constrained=True``
    the ``dmpc_constrained`` controller on its design with its observer.

    Raises
    ------
    CodegenError
        For an unknown ``kind``, or ``constrained``/``observer`` with another kind than
        ``dmpc``.
    """
    from ..defaults import CODEGEN_CLAMP
    from ..defaults import default_controller as registry_default

    if constrained and kind != "dmpc":
        raise CodegenError(
            f"constrained=True applies to the dmpc only, not to controller = {kind!r}"
        )
    if observer and kind != "dmpc":
        raise CodegenError(f"observer=True applies to the dmpc only, not to controller = {kind!r}")
    if kind not in CONTROLLERS:
        raise CodegenError(f"controller = {kind!r} is not known; choose one of {list(CONTROLLERS)}")
    if observer:
        ctrl = registry_default("dmpc_observer", plant)
        if not constrained:
            return ctrl
        from ..dmpc.constrained import ConstrainedDMPC

        ref = registry_default("dmpc_constrained", plant)
        return ConstrainedDMPC(
            ctrl.design,
            float(ref.u_min[0]),
            float(ref.u_max[0]),
            window=int(ref.window),
            limits=ref.guard.limits,
            observer=ctrl.observer,
        )
    if kind == "dmpc":
        if constrained:
            return registry_default("dmpc_constrained", plant)
        return registry_default("dmpc", plant, clamp=CODEGEN_CLAMP)
    return registry_default(kind, plant)


def generate_controller(
    controller: Any, out_dir: str | Path, *, model: str, real: str = "double"
) -> ControllerBinding:
    """Generate the C module of a controller object (dispatch on its class), with every
    real number of C type ``real`` (``"double"`` or ``"float"``).

    Raises
    ------
    CodegenError
        When no generator exists for the controller's class.
    """
    from ..dmpc import DMPCController
    from ..dmpc.constrained import ConstrainedDMPC
    from .observer import dmpc_obs_binding, generate_dmpc_obs, is_observer_controller

    if is_observer_controller(controller):
        module = generate_dmpc_obs(controller, out_dir, model=model, real=real)
        return dmpc_obs_binding(module, real)
    if isinstance(controller, ConstrainedDMPC):
        from .cdmpc import cdmpc_binding, generate_cdmpc

        return cdmpc_binding(generate_cdmpc(controller, out_dir, model=model, real=real))
    if isinstance(controller, DMPCController):
        from .dmpc import dmpc_binding, generate_dmpc

        return dmpc_binding(generate_dmpc(controller, out_dir, model=model, real=real))
    from ..pid import PID

    if isinstance(controller, PID):
        from .pid import generate_pid, pid_binding

        return pid_binding(generate_pid(controller, out_dir, model=model, real=real))
    from .mrac import is_mrac

    if is_mrac(controller):
        from .mrac import generate_mrac, mrac_binding

        return mrac_binding(generate_mrac(controller, out_dir, model=model, real=real))
    raise CodegenError(
        f"no C generator for {type(controller).__name__}; generate a DMPCController "
        "(clamp=True), a ConstrainedDMPC, an MRAC or a PID"
    )


def generate_code(
    controller: str | Any = "dmpc",
    out_dir: str | Path = "pave_codegen",
    *,
    plant: Plant | None = None,
    scenario: Scenario | None = None,
    model: str = "apt_load_system",
    constrained: bool = False,
    observer: bool = False,
    real: str = "double",
) -> CodegenResult:
    """Generate a controller in C with the plant, an example client and a README.

    Parameters
    ----------
    controller
        ``"dmpc"``, ``"mrac"``, ``"pid"`` (the defaults of :func:`default_controller`)
        or a controller object (``DMPCController(clamp=True)``, an MRAC controller,
        ``PID``) whose design is baked in.
    out_dir
        Directory to write (created if missing; files of the same name are replaced).
    plant
        The plant (default :func:`pavedesign.plant.load_model` of ``model``).
    scenario
        Closed loop run by ``example_main.c`` (default
        :func:`pavedesign.scenarios.step_scenario`: 0.5 t -> 4 t at 1 s, 60 s).
    model
        Model name or TOML path, used when ``plant`` is not given.
    constrained
        With ``controller="dmpc"``: generate the constrained DMPC (``pave_cdmpc``, QP
        solved by CasADi's generated qrqp) instead of the unconstrained one.
    observer
        With ``controller="dmpc"``: the output-feedback DMPC that measures only the load
        (``pave_dmpc_obs``, ``pavedesign codegen --observer``; with ``constrained`` the
        constrained one); ``example_main.c`` then passes it the load alone.
    real
        C type of every real number of the controller, the plant and the example:
        ``"double"`` or ``"float"`` (single precision, for a microcontroller's FPU;
        ``pavedesign codegen --real float``).

    Returns
    -------
    CodegenResult

    Raises
    ------
    CodegenError
        For an unknown controller or one that cannot be generated.
    """
    plant = load_model(model) if plant is None else plant
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if isinstance(controller, str):
        obj = default_controller(controller, plant, constrained=constrained, observer=observer)
    else:
        obj = controller
    check_real(real)
    measured = getattr(obj, "measured", None)
    if measured is not None and tuple(measured) != ("load_t",):
        raise CodegenError(
            f"the observer measures {tuple(measured)!r}, but example_main.c's plant outputs "
            "the load only; design the observer with measured=('load_t',) (the default) "
            "or call pavedesign.codegen.observer.generate_dmpc_obs directly"
        )
    binding = generate_controller(obj, out, model=str(model), real=real)
    dt = float(obj.dt)
    if not (math.isfinite(dt) and dt > 0):
        raise CodegenError(f"controller dt = {obj.dt!r} must be a positive number of seconds")
    sys_d = plant.linearize("load_t").discretize(dt, warn=False)
    plant_mod = generate_plant(
        sys_d, out, d_nominal=plant.nominal_disturbance, model=str(model), real=real
    )

    scenario = step_scenario() if scenario is None else scenario
    sources = ["example_main.c", binding.module.source.name, plant_mod.source.name]
    build = format_command(["gcc", *CFLAGS, *sources, "-o", "example", *LIBS])
    example, n_samples = _write_example(out, binding, plant, scenario, dt, build, real)
    readme = _write_readme(out, binding, plant, scenario, n_samples, dt, build, real)
    return CodegenResult(out, binding, plant_mod, example, readme, build)


def _write_example(
    out: Path,
    binding: ControllerBinding,
    plant: Plant,
    scenario: Scenario,
    dt: float,
    build: str,
    real: str,
) -> tuple[Path, int]:
    """Write ``example_main.c``, the closed loop of ``scenario``; its path and samples."""
    start = LoopStart.of(plant, scenario, dt)
    r, d, u0, x0 = start.r, start.d, start.u0, start.x0
    lo, hi = plant.valve_range

    example = out / "example_main.c"
    literals = float_literals if real == "float" else str
    example.write_text(
        literals(
            render(
                "example_main.c.tmpl",
                VERSION=__version__,
                CONTROLLER=binding.kind,
                CONTROLLER_HEADER=binding.header,
                BUILD_COMMAND=build,
                SCENARIO=scenario.name,
                SCENARIO_DESCRIPTION=scenario.description or scenario.name,
                OUTPUT_UNIT="t",
                U0_TXT=f"{u0:.6g}",
                N_SAMPLES=r.size,
                R_TABLE=_wrap([c_double(v, real) for v in r]),
                D_TABLE=_wrap([c_array(row, real) for row in d], per_line=2),
                **valve_values(lo, hi, real),
                **real_values(real),
                X0=c_array(x0, real),
                U0=c_double(u0, real),
                STATE_TYPE=binding.state_type,
                INIT_CALL=binding.init_call("x", "pave_plant_output(x)", "u_plant"),
                STEP_CALL=binding.step_call("x", "y", "r"),
            )
        ),
        encoding="utf-8",
    )
    return example, int(r.size)


def _write_readme(
    out: Path,
    binding: ControllerBinding,
    plant: Plant,
    scenario: Scenario,
    n_samples: int,
    dt: float,
    build: str,
    real: str,
) -> Path:
    """Write ``README.md``: the files, the build command, the scenario and the API."""
    lo, hi = plant.valve_range
    files = [
        (binding.module.header.name, f"API of the {binding.title} (read this)"),
        (binding.module.source.name, "wrapper: the API around the CasADi-generated step"),
        (binding.module.casadi_source.name, "CasADi-generated step (included by the wrapper)"),
        *((p.name, "constrained DMPC (included by the wrapper)") for p in binding.module.extra),
        ("pave_plant.h", "API of the zero-order-hold plant model"),
        ("pave_plant.c", "wrapper of the generated plant step"),
        ("pave_plant_casadi.c", "CasADi-generated plant step (included by the wrapper)"),
        ("example_main.c", "closed-loop example, prints t,r,y,u as CSV"),
    ]
    readme = out / "README.md"
    kind_arg = "dmpc" if binding.kind.startswith(("cdmpc", "dmpc")) else binding.kind
    flag = " --observer" if binding.kind.startswith("dmpc_obs") else ""
    flag += " --constrained" if binding.kind in ("cdmpc", "dmpc_obs_constrained") else ""
    flag += " --real float" if real == "float" else ""
    readme.write_text(
        render(
            "README.md.tmpl",
            VERSION=__version__,
            CONTROLLER_TITLE=binding.title,
            COMMAND=f"pavedesign codegen --controller {kind_arg}{flag} --out {out}",
            FILE_TABLE="\n".join(f"| `{name}` | {what} |" for name, what in files),
            BUILD_COMMAND=build,
            SCENARIO=scenario.name,
            SCENARIO_DESCRIPTION=scenario.description or scenario.name,
            N_SAMPLES=n_samples,
            DT=f"{dt:g}",
            OUTPUT_UNIT="in t",
            API=binding.api,
            **valve_values(lo, hi),
        ),
        encoding="utf-8",
    )
    return readme
