"""Values that are probably in the wrong unit: warnings (:class:`~rbfcontrol.errors.UnitWarning`) that name
the key, the value and the likely unit. They never refuse: a value can be odd and right.

The rules, each a function below:

- :func:`angle_rad`: an angle in a radian key over 2π (360°) in magnitude: degrees?
  (DH ``alpha``, ``offset``, ``qlim``; ``controller.rbf.q_box``, ``centres_q``; ``robot.locked_joints``).
- :func:`range_deg`: a range in a degree key whose two ends are less than 2π apart, i.e. under 6.3°:
  radians? (DH ``qlim_deg``).
- :func:`angle_deg`: an angle in a degree key that is a multiple of π/4 to four digits and not a whole
  number of degrees (1.5708): radians? (DH ``alpha_deg``, ``offset_deg``).
- :func:`posture_deg`: joint angles in a degree key, all under 2π in magnitude and not all zero:
  radians? (``robot.ik_seed_deg``, ``posture.rest_deg``).
- :func:`length_m`: a length over ``MAX_LENGTH_M`` = 10 m: millimetres? (DH ``a``, ``d``, ``base`` and
  ``tool`` ``xyz``; ``trajectory.center``, ``radius``; ``environment.position``).
- :func:`reference_speed`: a reference whose peak speed over the run exceeds ``MAX_REFERENCE_SPEED_M_S`` =
  10 m/s (the fastest arms, delta pickers, reach about that at the tool; an industrial arm's tip 1-3 m/s);
  with ω over 2π rad/s (a turn a second), ``omega`` in degrees per second?

:data:`SCENARIO_RULES` names the rule of each scenario key (:func:`check_tables` applies them).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .errors import UnitWarning

TWO_PI = 2.0 * math.pi
MAX_LENGTH_M = 10.0  #: [m] a length beyond it is probably in millimetres
#: [m/s] a reference faster than this is beyond what an arm follows (the fastest, delta pickers, reach about
#: 10 m/s at the tool; an industrial arm's tip 1-3 m/s)
MAX_REFERENCE_SPEED_M_S = 10.0
_DIGITS_TOL = 5e-5  # [-] "to four digits": |value − kπ/4| below it


def _warn(source: str, key: str, text: str) -> None:
    warnings.warn(f"{source}: {key}: {text}", UnitWarning, stacklevel=4)


def _values(value: Any) -> np.ndarray:
    """The numbers of ``value`` as floats; none for what is not a (list of) number(s) a float can hold (the
    tables' own validation names that value; a warning is no place to fail)."""
    try:
        return np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError, OverflowError):
        return np.zeros(0)


def _show(value: Any) -> str:
    arr = _values(value)
    return f"{float(arr[0]):g}" if np.ndim(value) == 0 and arr.size else "[" + ", ".join(f"{x:g}" for x in arr) + "]"


def angle_rad(value: Any, *, source: str, key: str) -> None:
    """Warn when an angle (or any entry of a list of them) in radians exceeds 2π in magnitude."""
    arr = _values(value)
    if arr.size and float(np.max(np.abs(arr))) > TWO_PI:
        _warn(source, key, f"{_show(value)} rad is more than 2π (360°) in magnitude: degrees? "
                           f"({_show(value)}° = {_show(np.radians(arr))} rad)")


def range_deg(value: Any, *, source: str, key: str) -> None:
    """Warn when a [low, high] range in degrees spans less than 2π, i.e. under 6.3°."""
    arr = _values(value)
    if arr.size == 2 and 0.0 < float(arr[1] - arr[0]) < TWO_PI:
        _warn(source, key, f"{_show(value)}° spans only {float(arr[1] - arr[0]):.3g}°: radians? "
                           f"({_show(value)} rad = {_show(np.degrees(arr).round(1))}°)")


def angle_deg(value: Any, *, source: str, key: str) -> None:
    """Warn when an angle in degrees is a non-whole multiple of π/4 to four digits (e.g. 1.5708)."""
    x = float(value)
    quarters = round(x / (math.pi / 4))
    if quarters and x != round(x) and abs(x - quarters * math.pi / 4) < _DIGITS_TOL * max(abs(x), 1.0):
        _warn(source, key, f"{x:g}° is {quarters}π/4 to four digits: radians? ({x:g} rad = {math.degrees(x):.4g}°)")


def posture_deg(value: Any, *, source: str, key: str) -> None:
    """Warn when joint angles in degrees are all within ±2π and not all zero."""
    arr = _values(value)
    if arr.size and np.any(arr != 0.0) and float(np.max(np.abs(arr))) <= TWO_PI:
        _warn(source, key, f"{_show(value)}° are all within ±2π: radians? "
                           f"({_show(value)} rad = {_show(np.degrees(arr).round(1))}°)")


def length_m(value: Any, *, source: str, key: str) -> None:
    """Warn when a length (or any entry of a position) exceeds ``MAX_LENGTH_M`` in magnitude."""
    arr = _values(value)
    if arr.size and float(np.max(np.abs(arr))) > MAX_LENGTH_M:
        _warn(source, key, f"{_show(value)} m is longer than {MAX_LENGTH_M:g} m: millimetres? "
                           f"({_show(value)} mm = {_show(np.asarray(value, dtype=float) / 1e3)} m)")


def reference_speed(peak_speed_m_s: float, omega_rad_s: float | None, *, source: str,
                    key: str = "trajectory.omega") -> None:
    """Warn when the reference's peak speed [m/s] exceeds ``MAX_REFERENCE_SPEED_M_S``; ``omega_rad_s`` is its
    angular rate or base frequency [rad/s] (None if it has none), named with a degrees hint above 2π."""
    if peak_speed_m_s <= MAX_REFERENCE_SPEED_M_S:
        return
    value = "" if omega_rad_s is None else f"{omega_rad_s:g} rad/s "
    hint = (f": degrees per second? ({omega_rad_s:g}°/s = {math.radians(omega_rad_s):.4g} rad/s)"
            if omega_rad_s is not None and abs(omega_rad_s) > TWO_PI else "")
    _warn(source, key, f"{value}moves the reference at up to {peak_speed_m_s:.3g} m/s, faster than an arm follows "
                       f"({MAX_REFERENCE_SPEED_M_S:g} m/s){hint}")


Rule = Callable[..., None]
#: The rule of each scenario key ("table.key"; values of ``robot.locked_joints`` by its own rule).
SCENARIO_RULES: dict[str, Rule] = {
    "controller.rbf.q_box": angle_rad, "controller.rbf.centres_q": angle_rad,
    "robot.ik_seed_deg": posture_deg, "posture.rest_deg": posture_deg,
    "trajectory.center": length_m, "trajectory.radius": length_m, "environment.position": length_m,
}


def check_tables(data: Mapping[str, Any], *, source: str, rules: Mapping[str, Rule] = SCENARIO_RULES) -> None:
    """Apply ``rules`` to the values of ``data`` (validated tables of a scenario file) that are present."""
    for dotted, rule in rules.items():
        *tables, key = dotted.split(".")
        node: Any = data
        for table in tables:
            node = node.get(table, {}) if isinstance(node, Mapping) else {}
        if isinstance(node, Mapping) and key in node:
            rule(node[key], source=source, key=dotted)
    locked = data.get("robot", {}).get("locked_joints", {}) if isinstance(data.get("robot"), Mapping) else {}
    for name, value in (locked.items() if isinstance(locked, Mapping) else ()):
        angle_rad(value, source=source, key=f"robot.locked_joints.{name}")
