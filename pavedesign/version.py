"""The package version, a leaf module (the generated C records it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
