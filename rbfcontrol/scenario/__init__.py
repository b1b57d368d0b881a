"""Scenarios: the TOML schema and its validation, the built-in scenario files, ``build`` (scenario to
the closed loop's parts) and ``simulate``. Imports ``model``, ``control`` and ``sim``."""
