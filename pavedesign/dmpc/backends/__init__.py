"""QP back ends of the constrained DMPC, one module per solver (as qpsolvers' ``solvers/``).

Every back end (:class:`~pavedesign.dmpc.qp_problem.QPBackend`) solves

.. math::
    \\min_z \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.} \\quad l \\le A z \\le u

with ``P`` and ``A`` fixed at ``setup(qp)`` and ``q``, ``l``, ``u`` affine in the step's
parameters ``p1`` (:class:`~pavedesign.dmpc.qp_problem.ConstrainedQP`, Wang 2009 Section
3.6).  ``solve(p1, cold=...)`` never raises: a failure is a
:class:`~pavedesign.dmpc.qp_problem.QPSolution` whose ``status`` says why.  Duals follow
OSQP's sign convention (``y_i > 0``: upper bound active), so the KKT conditions read
:math:`P z + q + A^T y = 0`.

- :mod:`.osqp`: :class:`OSQPBackend` (default), preconditioned, certified two-stage solve;
- :mod:`.daqp`: :class:`DaqpBackend`, DAQP's dual active set through ``daqp.Model``;
- :mod:`.qpsolvers`: :class:`QpsolversBackend`, any dense solver of qpsolvers.
"""

from __future__ import annotations

from ...errors import SettingsError
from ..qp_problem import QPBackend
from .daqp import DaqpBackend
from .osqp import OSQPBackend, QPSettings
from .qpsolvers import QpsolversBackend

__all__ = ["DaqpBackend", "OSQPBackend", "QPSettings", "QpsolversBackend", "make_backend"]


def make_backend(backend: str | QPBackend, settings: QPSettings | None = None) -> QPBackend:
    """Build a back end from a name or pass a :class:`~pavedesign.dmpc.qp_problem.QPBackend`
    object through.

    Parameters
    ----------
    backend
        ``"osqp"`` (:class:`OSQPBackend` with ``settings``), ``"daqp"``
        (:class:`DaqpBackend`), ``"qpsolvers:<solver>"`` (any installed qpsolvers solver,
        e.g. ``"qpsolvers:daqp"``), or a back-end object.
    settings
        :class:`QPSettings` of the OSQP back end (the other back ends take none).

    Raises
    ------
    SettingsError
        For an unknown name, a back end whose package is missing, or an object that does
        not follow the protocol.
    """
    if isinstance(backend, str):
        if backend == "osqp":
            return OSQPBackend(settings)
        if backend == "daqp":
            return DaqpBackend()
        if backend.startswith("qpsolvers:"):
            return QpsolversBackend(backend.split(":", 1)[1])
        raise SettingsError(
            f"backend = {backend!r} is unknown; use 'osqp', 'daqp' or 'qpsolvers:<solver>' "
            "(e.g. 'qpsolvers:daqp') or a QPBackend object"
        )
    if not isinstance(backend, QPBackend):
        raise SettingsError(
            f"backend {backend!r} lacks name/setup(qp)/solve(p1, cold=...); see "
            "pavedesign.dmpc.qp_problem.QPBackend"
        )
    return backend
