"""Laguerre DMPC (paper Section II.C after Wang 2009, ch. 1 and 3).

- :func:`design_dmpc`, :func:`design_for_plant` -> frozen :class:`DMPCDesign`
  (gain ``K``, ``Omega``, ``Psi``, law and closed loop; its review is
  :mod:`pavedesign.review`);
- :class:`DMPCController`: the unconstrained receding-horizon law (Eq. 39);
- :class:`ConstrainedDMPC`: the QP in the Laguerre coefficients every sample (OSQP or
  qpsolvers back ends, :class:`QPStatus`), the valve range never left;
- :func:`classical_dmpc`: Wang's chapter-1 DMPC, the baseline of the comparisons.

See ``docs/dmpc.md`` for the formulation and where it departs from the paper's print.
"""

from .augmented import augmented_model
from .classical import ClassicalDMPC, classical_dmpc
from .constrained import ConstrainedDMPC, QPRecord
from .controller import DMPCController
from .design import DEFAULT_R_W, DMPCDesign, design_dmpc, design_for_plant
from .qp import OSQPBackend, QPBackend, QPResult, QPSettings, QpsolversBackend, QPStatus

__all__ = [
    "DEFAULT_R_W",
    "ClassicalDMPC",
    "ConstrainedDMPC",
    "DMPCController",
    "DMPCDesign",
    "OSQPBackend",
    "QPBackend",
    "QPRecord",
    "QPResult",
    "QPSettings",
    "QPStatus",
    "QpsolversBackend",
    "augmented_model",
    "classical_dmpc",
    "design_dmpc",
    "design_for_plant",
]
