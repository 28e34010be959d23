"""pavedesign: control design for the load-application system of an accelerated
pavement testing machine (after Reyes Ortiz et al.)."""

from .errors import (
    CodegenError,
    DesignError,
    ModelFileError,
    PavedesignError,
    SettingsError,
    UnitDimensionError,
)
from .lti import StateSpace
from .plant import Plant, load_model

__version__ = "0.1.0"

__all__ = [
    "CodegenError",
    "DesignError",
    "ModelFileError",
    "PavedesignError",
    "Plant",
    "SettingsError",
    "StateSpace",
    "UnitDimensionError",
    "load_model",
]
