"""How a generated controller module is called from C (example, bench harness, README)."""

from __future__ import annotations

from dataclasses import dataclass

from .plant import GeneratedModule

__all__ = ["ControllerBinding"]


@dataclass(frozen=True)
class ControllerBinding:
    """A generated controller module and the C calls that drive it.

    Attributes
    ----------
    module
        The generated files.
    kind
        ``"dmpc"``, ``"cdmpc"``, ``"mrac"`` or ``"pid"``.
    title
        One line for the README.
    state_type
        C type of the run-time state (``pave_dmpc_state``).
    feedback
        ``"state"`` (the step takes ``xm``, ``y``, ``r``), ``"output"`` (``y``, ``r``) or
        ``"signals"`` (an array of the measured signals and ``r``: the observer-based
        DMPC; the example passes the one measured load).
    api
        Markdown text listing the API (for the README).
    real
        The C type of the generated reals (the example's array of signals).
    """

    module: GeneratedModule
    kind: str
    title: str
    state_type: str
    feedback: str
    api: str
    real: str = "double"

    @property
    def header(self) -> str:
        """File name of the API header."""
        return self.module.header.name

    def init_call(self, x: str, y: str, u: str) -> str:
        """C expression that initialises ``s`` from state ``x``, output ``y``, voltage ``u``."""
        if self.feedback == "state":
            return f"{self.module.name}_init(&s, {x}, {u})"
        if self.feedback == "signals":
            return f"{self.module.name}_init(&s, (const {self.real}[1]){{{y}}}, {u})"
        return f"{self.module.name}_init(&s, {y}, {u})"

    def step_call(self, x: str, y: str, r: str) -> str:
        """C expression of one step with measurement ``x``/``y`` and reference ``r``."""
        if self.feedback == "state":
            return f"{self.module.name}_step(&s, {x}, {y}, {r})"
        if self.feedback == "signals":
            return f"{self.module.name}_step(&s, &{y}, {r})"
        return f"{self.module.name}_step(&s, {y}, {r})"
