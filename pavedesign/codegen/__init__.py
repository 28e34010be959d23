"""C code generation for the controllers: CasADi codegen + C wrappers.

Each controller's step -- the law with its internal state, the 0-24 V clamp, the
anti-windup and the bad-measurement fallback of the Python class -- is written as a
CasADi Function, generated as C by CasADi and wrapped in a small hand-written,
documented, reentrant and allocation-free C API (templates in
``pavedesign/codegen/templates``):

- ``pave_dmpc_*``: unconstrained Laguerre DMPC (:mod:`.dmpc`);
- ``pave_cdmpc_*``: constrained Laguerre DMPC, QP by CasADi's qrqp (:mod:`.cdmpc`);
- ``pave_dmpc_obs_*``: the output-feedback DMPC (observer on the load; unconstrained or
  around the constrained step) (:mod:`.observer`);
- ``pave_mrac_*``: the paper's MRAC (:mod:`.mrac`);
- ``pave_pid_*``: the PID baseline (:mod:`.pid`);
- ``pave_plant_*``: the zero-order-hold plant (:mod:`.plant`).

:func:`generate_code` (``pavedesign codegen``) writes one controller, the plant,
``example_main.c`` and a README; :mod:`.build` compiles with the project's strict
flags; :mod:`.ctypes_api` loads compiled code into Python; :mod:`.stack` measures the
worst-case stack of a step (stated in the constrained header).  The fuzz harness, the
cross-compilation and the timing mains are tools of the checkout (``tools/``), not of the
package.  See ``docs/codegen.md``.
"""

from .build import CFLAGS, compile_executable, compile_shared, find_compiler
from .ctypes_api import CDmpc, CDmpcObs, CMrac, CPid, CPlant, load_library
from .generate import CONTROLLERS, CodegenResult, default_controller, generate_code
from .plant import GeneratedModule, generate_plant

__all__ = [
    "CDmpc",
    "CDmpcObs",
    "CFLAGS",
    "CMrac",
    "CPid",
    "CPlant",
    "CONTROLLERS",
    "CodegenResult",
    "GeneratedModule",
    "compile_executable",
    "compile_shared",
    "default_controller",
    "find_compiler",
    "generate_code",
    "generate_plant",
    "load_library",
]
