"""One validation layer for the values read from TOML files, flags and Python arguments.

Each function takes the value, where it came from (``source``, e.g. the file) and its key (e.g.
``link[2].mass``), and returns a clean Python/NumPy value or raises the given :class:`InputError`
subclass with a message naming the key. ``tomllib`` accepts ``nan`` and ``inf``: they stop here.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from . import files
from .errors import InputError, PhysicallyImplausibleInertia, bracket_unit, suggest_key


def load_toml(path: str | Path, error: type[InputError]) -> dict[str, Any]:
    """A TOML file's tables, or ``error`` naming the file: :func:`rbfcontrol.files.read_toml`, the one way in
    for files (kept here for the readers that call it by this name)."""
    return files.read_toml(path, error)


def check_keys(
    table: Mapping[str, Any],
    allowed: Iterable[str],
    *,
    source: str,
    prefix: str,
    error: type[InputError],
    required: Iterable[str] = (),
) -> None:
    """Refuse unknown keys (suggesting the nearest valid one; of the same unit, with its unit, where ``allowed``
    maps each key to its schema description: ``errors.suggest_key``) and missing required keys."""
    units = {k: bracket_unit(str(text)) for k, text in allowed.items()} if isinstance(allowed, Mapping) else None
    allowed = list(allowed)
    for key in table:
        if key not in allowed:
            raise error(
                f"unknown key{suggest_key(key, allowed, units)}; allowed: {', '.join(allowed)}",
                source=source,
                key=f"{prefix}{key}",
            )
    for key in required:
        if key not in table:
            raise error("required key is missing", source=source, key=f"{prefix}{key}")


def real(
    value: Any,
    *,
    source: str,
    key: str,
    error: type[InputError],
    minimum: float | None = None,
    strict_minimum: bool = False,
    maximum: float | None = None,
    unit: str = "",
) -> float:
    """A finite real number, optionally bounded below (``> minimum`` if ``strict_minimum``)."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise error(f"must be a number, got {value!r}", source=source, key=key)
    try:
        number = float(value)
    except OverflowError as err:  # TOML integers have no bound
        raise error(f"must be a finite number, got an integer of {len(str(abs(value)))} digits", source=source,
                    key=key) from err
    unit_text = f" {unit}" if unit else ""
    if not math.isfinite(number):
        raise error(f"must be a finite number, got {number}", source=source, key=key)
    if minimum is not None:
        if strict_minimum and number <= minimum:
            raise error(f"must be > {minimum:g}{unit_text}, got {number:g}", source=source, key=key)
        if not strict_minimum and number < minimum:
            raise error(f"must be >= {minimum:g}{unit_text}, got {number:g}", source=source, key=key)
    if maximum is not None and number > maximum:
        raise error(f"must be <= {maximum:g}{unit_text}, got {number:g}", source=source, key=key)
    return number


def vector(
    value: Any,
    length: int | None,
    *,
    source: str,
    key: str,
    error: type[InputError],
    minimum: float | None = None,
    maximum: float | None = None,
) -> npt.NDArray[np.float64]:
    """A finite float vector of the given length (any length if ``None``), optionally bounded."""
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError as err:  # TOML integers have no bound
        raise error("must hold finite numbers, got an integer too large for a float", source=source, key=key) from err
    except (TypeError, ValueError) as err:
        raise error(f"must be a list of numbers, got {value!r}", source=source, key=key) from err
    if arr.ndim != 1 or (length is not None and arr.shape[0] != length):
        want = f"{length} numbers" if length is not None else "a flat list of numbers"
        raise error(f"must be {want}, got shape {arr.shape}", source=source, key=key)
    if not np.all(np.isfinite(arr)):
        raise error(f"must hold finite numbers, got {arr.tolist()}", source=source, key=key)
    if minimum is not None and np.any(arr < minimum):
        raise error(f"entries must be >= {minimum:g}, got {arr.tolist()}", source=source, key=key)
    if maximum is not None and np.any(arr > maximum):
        raise error(f"entries must be <= {maximum:g}, got {arr.tolist()}", source=source, key=key)
    return arr


def boolean(value: Any, *, source: str, key: str, error: type[InputError]) -> bool:
    """true or false (TOML's booleans; not 0, 1 or a string)."""
    if not isinstance(value, bool):
        raise error(f"must be true or false, got {value!r}", source=source, key=key)
    return value


def choice(value: Any, options: Iterable[str], *, source: str, key: str, error: type[InputError]) -> str:
    """One of a fixed set of strings."""
    options = list(options)
    if not isinstance(value, str) or value not in options:
        hint = suggest_key(value, options) if isinstance(value, str) else ""
        raise error(
            f"must be one of {', '.join(repr(o) for o in options)}, got {value!r}{hint}",
            source=source,
            key=key,
        )
    return value


#: Bound [m] on every length read from a file (DH a and d, base, tool and origin offsets, centres of mass):
#: far beyond any arm, and small enough that products of lengths and masses in the dynamics stay finite.
MAX_LENGTH_M = 1.0e3
#: Relative slack [-] of the positive-semi-definiteness and triangle-inequality tests on an inertia.
INERTIA_RTOL = 1e-9
#: An inertia whose smallest eigenvalue is negative but at least -this × its largest [-] is read as published, with
#: a warning (a published table's rounding: Tiago's antenna links, -3.5e-8 kg m²); below it, it is refused.
INERTIA_NEGATIVE_RTOL = 1e-6


def inertia(tensor: npt.NDArray[np.float64], *, source: str, key: str, error: type[InputError],
            stacklevel: int = 3) -> None:
    """Refuse an inertia [kg m²] that is not positive semi-definite beyond :data:`INERTIA_NEGATIVE_RTOL`; warn
    (do not refuse) one slightly negative within it, or whose principal moments break the triangle inequality
    (physically impossible, but published tables carry them)."""
    eig = np.linalg.eigvalsh(tensor)
    scale = max(float(np.max(np.abs(eig))), 1e-300)
    if eig[0] < -INERTIA_NEGATIVE_RTOL * scale:
        raise error(f"must be positive semi-definite, has eigenvalue {eig[0]:.4g} kg m²", source=source, key=key)
    if eig[0] < -INERTIA_RTOL * scale:
        warnings.warn(f"{source}: {key}: smallest eigenvalue {eig[0]:.4g} kg m² is negative, within "
                      f"{INERTIA_NEGATIVE_RTOL:g} of the largest ({eig[-1]:.4g} kg m²); read as published",
                      PhysicallyImplausibleInertia, stacklevel=stacklevel + 1)
    elif eig[0] + eig[1] < eig[2] * (1 - INERTIA_RTOL) - 1e-15:
        warnings.warn(f"{source}: {key}: principal moments {np.round(eig, 6).tolist()} kg m² break the triangle "
                      "inequality (no rigid body has them); kept as given",
                      PhysicallyImplausibleInertia, stacklevel=stacklevel + 1)


def finite_array(name: str, value: Any, shape: tuple[int, ...] | None = None) -> npt.NDArray[np.float64]:
    """A Python-API argument as a finite float64 array of the expected shape (NaN never reaches
    Pinocchio, which would pass it through silently)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except OverflowError as err:  # a Python integer past a float's range
        raise InputError("must be finite numbers, got an integer too large for a float", key=name) from err
    except (TypeError, ValueError) as err:
        raise InputError(f"must be numbers, got {value!r}", key=name) from err
    if shape is not None and arr.shape != shape:
        raise InputError(f"expected shape {shape}, got {arr.shape}", key=name)
    if not np.all(np.isfinite(arr)):
        raise InputError(f"must be finite, got {arr.tolist()}", key=name)
    return arr
