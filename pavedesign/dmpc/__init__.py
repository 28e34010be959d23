"""Laguerre DMPC (paper Section II.C after Wang 2009, ch. 1 and 3).

- :func:`design_dmpc`, :func:`design_for_plant` -> frozen :class:`DMPCDesign`
  (gain ``K``, ``Omega``, ``Psi``, law and closed loop; its review is
  :mod:`pavedesign.review`);
- :class:`DMPCController`: the unconstrained receding-horizon law (Eq. 39);
- :func:`design_constrained` (:class:`ConstrainedSettings`) -> frozen
  :class:`ConstrainedQP`, the constrained law's QP as data (no solver);
- :class:`ConstrainedDMPC`: the QP in the Laguerre coefficients every sample (OSQP, DAQP or
  qpsolvers back ends of :mod:`.backends`, :class:`QPBackend`, :class:`QPStatus`), the
  valve range never left;
- :func:`classical_dmpc`: Wang's chapter-1 DMPC, the baseline of the comparisons.

See ``docs/dmpc.md`` for the formulation and where it departs from the paper's print.
"""

from .augmented import augmented_model
from .backends import DaqpBackend, OSQPBackend, QPSettings, QpsolversBackend, make_backend
from .classical import ClassicalDMPC, classical_dmpc
from .constrained import ConstrainedDMPC, QPRecord
from .constrained_design import ConstrainedSettings, design_constrained
from .controller import DMPCController
from .design import DEFAULT_R_W, DMPCDesign, design_dmpc, design_for_plant
from .qp_problem import ConstrainedQP, QPBackend, QPSolution, QPStatus

__all__ = [
    "DEFAULT_R_W",
    "ClassicalDMPC",
    "ConstrainedDMPC",
    "ConstrainedQP",
    "ConstrainedSettings",
    "DMPCController",
    "DMPCDesign",
    "DaqpBackend",
    "OSQPBackend",
    "QPBackend",
    "QPRecord",
    "QPSettings",
    "QPSolution",
    "QPStatus",
    "QpsolversBackend",
    "augmented_model",
    "classical_dmpc",
    "design_constrained",
    "design_dmpc",
    "design_for_plant",
    "make_backend",
]
