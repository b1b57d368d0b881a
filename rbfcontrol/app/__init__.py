"""The command line, the run-and-write of a run's outputs, and the figures. Nothing outside ``app``
imports it."""
