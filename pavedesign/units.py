"""Units: the one pint unit registry of pavedesign.

Every quantity with a unit (model files, the dimensional audit of
:mod:`pavedesign.audit`) is built on :data:`ureg`; loads in ``t`` are tonne-force.
This module imports nothing of pavedesign.
"""

from __future__ import annotations

import pint

__all__ = ["ureg"]

#: The one unit registry of pavedesign.  Loads in 't' are tonne-force.
ureg: pint.UnitRegistry = pint.UnitRegistry()
