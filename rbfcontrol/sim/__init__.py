"""Simulation: reference trajectories, the plant (integrator, force sensor, payload), planning and
feasibility, and the closed loop on plain objects. Imports ``model`` and ``control``."""
