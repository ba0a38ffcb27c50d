"""The version of gpdmp (one place; ``gpdmp_cli.__version__`` re-exports it)."""

__version__ = "0.1.0"
