"""The compiled engine's declaration: what it implements, and which path a run takes.

The compiled engine of a single run is the fused period (:mod:`.fused_period`: measurement, eq. 16, eqs. 18-23 and the
log's row in one kernel of :mod:`.period_kernels`) and the C++ plant step (:mod:`.native_plant`,
``plant_step.cpp``: RK4 on Pinocchio's ABA with the wall of eq. 25). It implements, and only this:

- the controllers pd, exact, nominal, rbf and parametric (:data:`CONTROLLERS`), rbf with each of its adaptive laws
  (:data:`LAWS`: eq. 23 alone, ``composite``, ``rls``, as :mod:`rbfcontrol.control.laws` defines them) and any of
  its adaptation options (σ-modification, dead zone, projection): the controller's
  compiled step (:func:`rbfcontrol.control.torque.law_gap`), which the fused period runs too; parametric (Slotine
  and Li) with each of those laws, its friction columns and base parameters, on 3 joints and redundant arms, in the
  fused period alone (:mod:`.parametric_period`: Y_SL, J̄ and J̇ from the C++ copy of the controller's arm), not its
  projection onto physical parameters (``controller.theta_projection``);
- a redundant arm's posture task, and exact's model: D, C, G and J̇ from a C++ copy of the controller's arm;
- the force sensor's noise and dropout, and a payload attached mid-run;
- the plant :class:`~rbfcontrol.sim.plant.Plant` itself (no subclass, override or stand-in), RK4 or
  semi-implicit Euler (:data:`INTEGRATORS`), joints revolute about x, y or z (:data:`JOINTS`), on the arm's model
  as it is (a payload or a new gravity rebuilds the compiled plant's copy), and the kernels' library built
  (``$RBFCONTROL_KERNELS`` not ``jit``, a C++ compiler found), its wall eq. (25)'s spring (no damping);
- or the MuJoCo plant (:class:`~rbfcontrol.sim.mujoco_plant.MujocoPlant`, ``plant.engine = "mujoco"``) with RK4,
  the spring wall (without damping) or MuJoCo's contact (whose F_e the period reads from it), its C++ step built
  (the mujoco wheel installed). ``implicitfast`` is not (``integrator``).

A batch (:func:`rbfcontrol.sim.batch.run_loops`) runs its episodes as single runs on threads, each on the path
it takes alone.

Everything else runs on the reference path, one Python call a period: the same equation kernels driven from
Python (:class:`rbfcontrol.control.torque.TaskSpaceTorque`), and the plant in NumPy on Pinocchio's Python API where
the C++ plant does not apply, with the same results to rounding (``tests/test_engine.py`` walks every scenario key;
each equation's NumPy reference is in docs/architecture.md's table). A run that cannot take the compiled
engine says why once (:class:`Engine`): the first feature it needs that the declaration lacks, which the
scenario layer names by its dotted key (:func:`rbfcontrol.scenario.build.engine_key`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

#: The controllers, laws and adaptation options of the compiled step (the controller's half of the engine) are
#: declared beside it, in rbfcontrol.control.torque (law_gap); this module lists them with the rest.
from ...control.torque import CONTROLLERS, LAWS, law_gap

#: Paths a run takes: the compiled engine, or the reference implementation.
COMPILED, REFERENCE = "compiled", "reference"
#: The integrators of the compiled plant, in the order of ``plant_step.cpp``'s integrator codes 0, 1.
INTEGRATORS = ("rk4", "euler")
#: Pinocchio's joint models of the compiled plant (``plant_step.cpp``'s joint codes 0, 1, 2).
JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ")
#: Every feature a run may need beyond the declaration, and what it is (the causes' words). Those the scenario
#: file sets have a dotted key (:func:`rbfcontrol.scenario.build.engine_key`); the others (an object passed
#: in Python, the machine) have none.
FEATURES = {
    "controller": "the controller",
    "law": "the adaptive law",
    "theta_projection": "the parametric controller's projection",
    "posture": "a redundant arm's posture task",
    "joints": "the arm's joints",
    "integrator": "the integrator",
    "plant": "the plant object",
    "plant_engine": "the plant's engine",
    "wall": "the wall's damping",
    "model": "the arm's model changed after the plant was built",
    "library": "the compiled library",
    "controller_object": "the controller object",
    "option": "a loop option",
}


@dataclass(frozen=True)
class Engine:
    """The path of one run: ``path`` (:data:`COMPILED` or :data:`REFERENCE`), the feature of :data:`FEATURES`
    that made it fall back (None when compiled), its dotted scenario key where the scenario sets it, and the
    cause in words."""

    path: str
    feature: str | None = None
    cause: str = "the compiled engine implements every part of this run"
    key: str | None = None

    @classmethod
    def fallback(cls, feature: str, detail: str) -> Engine:
        """The reference path, because of ``feature`` (a key of :data:`FEATURES`): ``detail`` says which value."""
        if feature not in FEATURES:
            raise ValueError(f"unknown engine feature {feature!r}")
        return cls(REFERENCE, feature, f"{FEATURES[feature]}: {detail}")

    def with_key(self, key: str | None) -> Engine:
        return replace(self, key=key)

    def meta(self) -> dict[str, Any]:
        """The ``engine`` entry of ``run.json`` and ``Result.meta``."""
        return {"path": self.path, "key": self.key, "cause": self.cause}


#: The declaration in words, for the fallback line.
SUMMARY = (f"controllers {' | '.join(CONTROLLERS)} (rbf with law {' | '.join(LAWS)}, σ, dead zone, projection; "
           f"parametric with law {' | '.join(LAWS)}, friction columns, base parameters, no projection), "
           f"sensor noise and dropout, a payload, the posture task, {' or '.join(INTEGRATORS)} on revolute joints, "
           "the MuJoCo plant with RK4 (spring wall or MuJoCo's contact)")


def fallback_line(meta: dict[str, Any]) -> str | None:
    """The one line a command prints on stderr for a run whose ``engine`` meta (:meth:`Engine.meta`) is the
    reference path, or None for a compiled run."""
    if meta.get("path") != REFERENCE:
        return None
    where = f" ({meta['key']})" if meta.get("key") else ""
    return f"rbfcontrol: the reference path{where}: {meta.get('cause')}; the compiled engine implements {SUMMARY}"


def period_gap(loop: Any) -> Engine | None:
    """Why the compiled period cannot run ``loop`` (a :class:`rbfcontrol.sim.loop.ClosedLoop` as it is built:
    its controller, payload, sensor, posture task), or None when it can: the first gap, in the order of
    :data:`FEATURES`."""
    gap = law_gap(loop.ctrl)
    if gap is not None:
        return Engine.fallback(*gap)
    contact = getattr(loop.plant, "contact_force", None) is not None
    if contact and getattr(getattr(loop.plant, "compiled_step", None), "contact_addresses", (0, 0))[0] == 0:
        return Engine.fallback("plant_engine", "mujoco's contact without its C++ step (the library is not built)")
    wall = getattr(loop, "wall", None)
    if wall is not None and wall.damping_n_s_m > 0 and not contact:
        return Engine.fallback("wall", f"{wall.damping_n_s_m:g} N s/m (the compiled period measures eq. 25's spring)")
    return None  # exact and the posture task also need the C++ model: rbfcontrol.sim.engine.native_plant.model_gap


def loop_engine(loop: Any, period: Engine | None, *, fused: bool = True) -> Engine:
    """The path of ``loop``: the period's gap (:func:`period_gap`), else the plant's (a stand-in, another arm
    object, or :attr:`rbfcontrol.sim.plant.Plant.engine_gap`), else the compiled engine."""
    if period is not None:
        return period
    if not fused:
        return Engine.fallback("option", "the reference path asked for (ClosedLoop(fused=False))")
    plant = loop.plant
    verify = getattr(plant, "verify_native", None)
    if verify is None:
        return Engine.fallback("plant", f"a stand-in {type(plant).__name__} steps it")
    if plant.robot is not loop.robot:  # the plant's arm (a [plant] table's changes): its kinematics must be the model's
        from ..plant_arm import kinematics_fingerprint

        if kinematics_fingerprint(plant.robot) != kinematics_fingerprint(loop.robot):
            return Engine.fallback("plant", "its arm's kinematics differ from the controllers' model's")
    if verify():
        return Engine(COMPILED)
    gap: Engine = plant.engine_gap
    return gap
