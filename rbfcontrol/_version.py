"""The version of rbfcontrol (read by pyproject.toml and the run metadata)."""

__version__ = "0.1.0"
