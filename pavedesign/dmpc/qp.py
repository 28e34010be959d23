"""QP settings and the choice of back end of the constrained DMPC.

Every back end (:class:`~pavedesign.dmpc.qp_problem.QPBackend`) solves

.. math::
    \\min_z \\tfrac12 z^T P z + q^T z \\quad \\text{s.t.} \\quad l \\le A z \\le u

with ``P`` and ``A`` fixed at ``setup(qp)`` and ``q``, ``l``, ``u`` affine in the step's
parameters (the form of the constrained Laguerre DMPC, Wang 2009 Section 3.6,
:class:`~pavedesign.dmpc.qp_problem.ConstrainedQP`).  A solve never raises: a failure is
a :class:`~pavedesign.dmpc.qp_problem.QPSolution` whose ``status`` is one of
:class:`QPStatus`, the single status enum of the package.  Dual variables follow OSQP's
sign convention (``y_i > 0``: upper bound active, ``y_i < 0``: lower bound active), so the
KKT conditions read :math:`P z + q + A^T y = 0`.

:func:`make_backend` builds one from a name: ``"osqp"`` (default,
:class:`~pavedesign.dmpc.osqp_backend.OSQPBackend`: a preconditioned copy of the QP,
loose ADMM tolerances followed by OSQP's polishing, ``SOLVED`` only when OSQP's residuals
certify the KKT conditions, :class:`QPSettings`; see docs/dmpc.md for the measurements
behind the defaults), ``"daqp"`` (DAQP's own Python API,
:mod:`pavedesign.dmpc.daqp_backend`) or ``"qpsolvers:<solver>"``
(:class:`~pavedesign.dmpc.qpsolvers_backend.QpsolversBackend`).
"""

from __future__ import annotations

import importlib

from ..errors import SettingsError
from .osqp_backend import OSQPBackend, QPSettings
from .qp_problem import OSQP_INFTY, QPBackend, QPStatus
from .qpsolvers_backend import QpsolversBackend

__all__ = ["OSQP_INFTY", "QPSettings", "QPStatus", "make_backend"]


def make_backend(backend: str | QPBackend, settings: QPSettings | None = None) -> QPBackend:
    """Build a back end from a name or pass a :class:`~pavedesign.dmpc.qp_problem.QPBackend`
    object through.

    Parameters
    ----------
    backend
        ``"osqp"`` (:class:`~pavedesign.dmpc.osqp_backend.OSQPBackend` with ``settings``),
        ``"daqp"`` (:class:`~pavedesign.dmpc.daqp_backend.DaqpBackend`, DAQP's own Python
        API), ``"qpsolvers:<solver>"`` (any installed qpsolvers solver, e.g.
        ``"qpsolvers:daqp"``), or a back-end object.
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
            try:  # h-daqp's module; imported by name so that it may be absent
                mod = importlib.import_module(".daqp_backend", __package__)
            except ImportError as e:
                raise SettingsError(
                    f"backend = 'daqp' needs pavedesign.dmpc.daqp_backend and the daqp "
                    f"package ({e}); use 'osqp' or 'qpsolvers:daqp'"
                ) from e
            return mod.DaqpBackend()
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
