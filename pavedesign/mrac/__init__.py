"""Model reference adaptive control by Lyapunov (paper Section II.B, Eq. 7-23).

- :mod:`.reference`: reference model from ``(t_s, rho)`` (Eq. 22-23);
- :mod:`.identification`: least-squares second-order fit of the plant (Eq. 8);
- :mod:`.controller`: the paper's MRAC with the consistent sign (:class:`MRAC`);
- :mod:`.state_space`: state-space Lyapunov MRAC (:class:`StateSpaceMRAC`);
- the map of the stable region over the adaptation gains by simulation is in the
  analysis layer: :func:`pavedesign.analysis.stability_map`.

See docs/mrac.md for the paper's defects and the choices made here.
"""

from ._common import DEFAULT_M0, DEFAULT_SIGMA_S, DEFAULT_SS_M0
from .controller import DEFAULT_GAMMA, MRAC
from .identification import (
    TABLE_II_RATES,
    SecondOrderFit,
    fit_second_order,
    fit_step_response,
    second_order_step,
)
from .reference import ReferenceModel, reference_model
from .state_space import DEFAULT_SS_GAMMA, StateSpaceMRAC

__all__ = [
    "DEFAULT_GAMMA",
    "DEFAULT_M0",
    "DEFAULT_SIGMA_S",
    "DEFAULT_SS_M0",
    "DEFAULT_SS_GAMMA",
    "MRAC",
    "TABLE_II_RATES",
    "ReferenceModel",
    "SecondOrderFit",
    "StateSpaceMRAC",
    "fit_second_order",
    "fit_step_response",
    "reference_model",
    "second_order_step",
]
