"""The adaptive law of the ``[controller]`` table: ``law`` and the gains of its own term
(:mod:`rbfcontrol.control.laws`); a gain of another law is refused, so that a file says what it runs."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .. import validate as v
from ..control.laws import LAWS, PredictionGains
from ..errors import ScenarioError

#: the keys of each law's own term
LAW_KEYS = {"tracking": (), "composite": ("composite",),
            "rls": ("rls_gain", "forgetting", "rls_every", "initial_covariance", "max_covariance")}
MAX_RLS_EVERY = 10_000  # [-] control periods between two rls updates (10 s at 1 kHz)


def law(ctl: Mapping[str, Any], s: str) -> tuple[str, PredictionGains]:
    """(law name, its gains) from the ``[controller]`` table."""
    name = v.choice(ctl.get("law", "tracking"), LAWS, source=s, key="controller.law", error=ScenarioError)
    for other, keys in LAW_KEYS.items():
        for key in keys:
            if key in ctl and other != name:
                raise ScenarioError(f"belongs to law = {other!r}, but law = {name!r}", source=s,
                                    key=f"controller.{key}")

    def num(key: str, default: float, **bounds: Any) -> float:
        return v.real(ctl.get(key, default), source=s, key=f"controller.{key}", error=ScenarioError, **bounds)

    every = ctl.get("rls_every", 10)
    if isinstance(every, bool) or not isinstance(every, int) or not 1 <= every <= MAX_RLS_EVERY:
        raise ScenarioError(f"must be a whole number from 1 to {MAX_RLS_EVERY}, got {every!r}", source=s,
                            key="controller.rls_every")
    initial = num("initial_covariance", 10.0, minimum=0.0, strict_minimum=True)
    return name, PredictionGains(
        composite_1_s=num("composite", 0.0, minimum=0.0, unit="1/s"),
        rls_gain=num("rls_gain", 1.0 if name == "rls" else 0.0, minimum=0.0, maximum=1.0),
        forgetting=num("forgetting", 1.0, minimum=0.0, strict_minimum=True, maximum=1.0),
        every=every, initial_covariance=initial,
        max_covariance=num("max_covariance", max(1.0e4, initial), minimum=initial))
