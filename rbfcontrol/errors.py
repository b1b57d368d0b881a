"""The exceptions of rbfcontrol.

Every error a user can cause is an :class:`RbfControlError`. Errors of the libraries underneath
(tomllib, yourdfpy, Pinocchio) are re-raised as one of these, ``from`` the original, so that a caller
catches one family and the command line prints one line (exit status 2) instead of a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping


class RbfControlError(Exception):
    """Base class of every error rbfcontrol raises on purpose."""


class InputError(RbfControlError, ValueError):
    """A value given by the user (file, flag or argument) is not acceptable.

    ``source`` names the file or argument, ``key`` the offending entry inside it; both appear in the
    message, so the message alone tells the user what to fix.
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None) -> None:
        self.source = source
        self.key = key
        where = ": ".join(part for part in (source, key) if part)
        super().__init__(f"{where}: {message}" if where else message)


class DHTableError(InputError):
    """A Denavit-Hartenberg table (TOML file, preset or Python object) is malformed."""


class URDFError(InputError):
    """A URDF is malformed, or has a structure Pinocchio would crash on or silently misread."""


class ScenarioError(InputError):
    """A scenario file or its values are malformed."""


class ModelFileError(InputError):
    """A learned model file (``model.npz``) that is missing, unreadable, or of another arm or network shape."""


class SweepSpecError(InputError):
    """A sweep spec file (``rbfcontrol sweep SPEC.toml``) or its values are malformed."""


class UnknownNameError(InputError, KeyError):
    """A name (preset, scenario, frame, controller...) that does not exist; the message lists the ones
    that do, nearest first."""

    def __init__(self, kind: str, name: str, known: Iterable[str], *, source: str | None = None) -> None:
        known = sorted(known)
        lowered = {k.lower(): k for k in known}  # PUMA finds puma560: case does not make a name far
        near = [lowered[k] for k in difflib.get_close_matches(str(name).lower(), list(lowered), n=3)]
        hint = f" (did you mean {', '.join(repr(n) for n in near)}?)" if near else ""
        self.name = name
        self.known = known
        super().__init__(
            f"unknown {kind} {name!r}{hint}; known: {', '.join(known)}", source=source, key=None
        )

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class SingularityError(RbfControlError):
    """The Jacobian is (nearly) singular: the workspace matrices would be meaningless."""

    def __init__(self, message: str, *, condition_number: float) -> None:
        self.condition_number = condition_number
        super().__init__(message)


class TooFewJointsError(InputError):
    """An arm with fewer than 3 moving joints: the 3-D position task of the workspace controllers needs at
    least 3."""


class UnreachableTrajectoryError(RbfControlError):
    """A reference trajectory leaves the reachable workspace or comes near a singularity."""

    def __init__(self, message: str, *, time_s: float) -> None:
        self.time_s = time_s
        super().__init__(message)


class ExcitationRangeError(UnreachableTrajectoryError, InputError):
    """A multisine excitation (``trajectory.kind = "multisine"``) whose planned path leaves the reach or the joint
    limits or nears a singularity: refused before the run like any unreachable path, and an input error naming
    the key to change (``key``, the amplitudes: the excursion's size)."""

    def __init__(self, message: str, *, time_s: float, source: str | None = None, key: str | None = None) -> None:
        InputError.__init__(self, message, source=source, key=key)
        self.time_s = time_s


class SimulationError(RbfControlError):
    """A closed-loop run stopped early (divergence, non-finite state, interruption).

    ``result`` holds the log up to the last good step, so nothing simulated is lost.
    """

    def __init__(self, message: str, *, time_s: float, result: object | None = None) -> None:
        self.time_s = time_s
        self.result = result
        super().__init__(message)


class ViewerError(RbfControlError):
    """The meshcat viewer failed: its server process (on 127.0.0.1) could not be started, stopped
    answering within its timeout or exited, or meshcat's viewer script cannot be inlined into the
    recorded page.

    Raised by :mod:`rbfcontrol.viewer`, which also re-exports it; a live run that loses its viewer warns
    and goes on instead.
    """


class PhysicallyImplausibleInertia(UserWarning):
    """A warning, not an error: an inertia tensor no rigid body can have (its principal moments break the
    triangle inequality), kept as published (e.g. the PUMA 560's lumped first link)."""


class ControlPeriodWarning(UserWarning):
    """A warning, not an error: a control period that can be stable but only just (the task-space velocity
    loop overshoots every period): :mod:`rbfcontrol.scenario.stability`."""


class UnitWarning(UserWarning):
    """A warning, not an error: a value that is probably in another unit than its key's (an angle of 90 in a
    radian key, a link of 500 m); :mod:`rbfcontrol.units` holds the rules."""


#: The unit a key's own name gives it (a suffix, or a word naming what it measures): an unknown key's guessed unit,
#: so that only known keys of that unit are suggested for it ("joint_noise_std" is an angle's noise, not a force's).
NAME_UNITS = (("_n_s_m", "N s/m"), ("_n_m", "N/m"), ("_rad_s", "rad/s"), ("_m_s", "m/s"), ("_deg", "deg"),
              ("_rad", "rad"), ("_hz", "Hz"), ("_kg", "kg"), ("_nm", "N m"), ("_m", "m"), ("_s", "s"), ("_n", "N"))
ANGLE_UNITS = frozenset({"deg", "rad"})  #: one quantity in two units: a key in either is suggested for the other
NAME_WORD_UNITS = (("joint", "rad"), ("angle", "rad"), ("encoder", "rad"), ("force", "N"))


def name_unit(key: str) -> str | None:
    """The unit a key's name says (:data:`NAME_UNITS`, :data:`NAME_WORD_UNITS`), or None."""
    low = key.lower()
    found = next((unit for suffix, unit in NAME_UNITS if low.endswith(suffix)), None)
    return found or next((unit for word, unit in NAME_WORD_UNITS if word in low), None)


def bracket_unit(text: str) -> str:
    """The unit a schema description starts with (``"[kg s²/m²] ..."`` gives ``"kg s²/m²"``), or ``""``."""
    return text[1:text.index("]")] if text.startswith("[") and "]" in text else ""


def suggest_key(key: str, known: Iterable[str], units: Mapping[str, str] | None = None) -> str:
    """Return ``" (did you mean 'x'?)"`` for the nearest known key, or ``""``. With ``units`` (known key: its
    unit), the suggestion shows its unit, and where the unknown key's name gives a unit (:func:`name_unit`) only
    keys of that unit are suggested, an angle's in degrees or radians alike (its unit shown says which:
    ``ik_seed_rad`` gets ``'ik_seed_deg' [deg]``)."""
    known = list(known)
    guessed = name_unit(key.rpartition(".")[2]) if units else None  # a dotted key's own name
    if units and guessed:
        alike = ANGLE_UNITS if guessed in ANGLE_UNITS else {guessed}
        known = [k for k in known if alike & set(units.get(k, "").split(" or "))]
    near = difflib.get_close_matches(key, known, n=1)
    if not near:
        return ""
    unit = (units or {}).get(near[0], "")
    return f" (did you mean {near[0]!r}{f' [{unit}]' if unit else ''}?)"
