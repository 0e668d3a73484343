"""Registers the built-in controllers, plants, scenarios, detectors and perturbation spaces (imported by the
registries)."""

from __future__ import annotations

from impact_lfd import perturbations as _pt
from impact_lfd import scenarios as _sc
from impact_lfd.registry import CONTROLLERS, DETECTORS, PLANTS, SCENARIOS, SPACES


def _mujoco(params):
    from impact_lfd.plant import MujocoPlant

    return MujocoPlant(params)


def _ode(params):
    from impact_lfd.ode import OdePlant

    return OdePlant(params)


def _contact(params, initial_mode=(0, 0)):
    from impact_lfd.modes import ModeTracker

    return ModeTracker(params, initial_mode)


def _observer(params, thresholds=None):
    from impact_lfd.detectors import MomentumObserver

    return MomentumObserver(params, thresholds)


def _jerk(params, bounds=None):
    from impact_lfd.detectors import JerkBound

    return JerkBound(params, bounds)


def _rs(model, params, solver=None):
    from impact_lfd.control.controllers import Controller, ImpactAwarePhases, SpreadReference

    ref = SpreadReference(model.reference(), params.controller.ref_acceleration)
    return Controller(params, ref, ImpactAwarePhases(), "rs", solver)


def _classical_reference(model, params):
    from impact_lfd.control.controllers import TimeIndexedReference
    from impact_lfd.errors import InputError

    if model.classical is None:
        raise InputError("this model file holds no classical baseline; re-run 'impact-lfd learn'")
    return TimeIndexedReference(model.classical, params.controller.ref_acceleration)


def _classical(model, params, solver=None):
    from impact_lfd.control.controllers import Controller, NoImpactPhases

    return Controller(params, _classical_reference(model, params), NoImpactPhases(), "classical", solver)


def _classical_interim(model, params, solver=None):
    from impact_lfd.control.controllers import Controller, ImpactAwarePhases

    return Controller(params, _classical_reference(model, params), ImpactAwarePhases(), "classical_interim", solver)


PLANTS.register("mujoco", _mujoco, "MuJoCo with soft contacts tuned to the exponential law (2-35)")
PLANTS.register("ode", _ode, "the thesis's ODE model (4-2) with scipy's Radau")
DETECTORS.register("contact", _contact, "the thesis's event rules (4-25..4-28) on the simulator's indentations")
DETECTORS.register("observer", _observer, "momentum observer: estimated external forces on the end effectors and "
                   "the box (no contact sensing), the rules 4-25..4-28 on them", tags=("kinematic",),
                   style={"color": "C0", "label": "momentum observer"})
DETECTORS.register("jerk", _jerk, "jerk bound learned from demonstrations (5-2-1, ref. [11]), no model, no "
                   "contact sensing", tags=("kinematic",), style={"color": "C2", "label": "jerk bound"})

CONTROLLERS.register("rs", _rs, "reference spreading: the extended reference of the detected mode (3-19), "
                     "feedforward in the impact phases", style={"color": "C0", "linestyle": "-", "label": "RS"})
CONTROLLERS.register("classical", _classical, "textbook time-indexed tracker (fig. 2-1a): e(t) = alpha(t) - x(t) "
                     "fed back through the impacts, no impact phase",
                     style={"color": "C3", "linestyle": "--", "label": "classical (textbook)"})
CONTROLLERS.register("classical_interim", _classical_interim, "time-indexed alpha(t) with RS's contact-triggered "
                     "impact phases: differs from RS in the error only",
                     style={"color": "C1", "linestyle": ":", "label": "classical with impact phases"})

for _s in (_sc.Nominal(), _sc.Offset(), _sc.Disturbed(), _sc.Reversed(), _sc.ImpactTimingLate(),
           _sc.ImpactTimingEarly()):
    SCENARIOS.register(_s.name, _s, type(_s).__doc__.strip().splitlines()[0], tags=("reproduce",))
for _s in (_sc.DisturbedEEPush(), _sc.ImpactTimingLatePulse()):
    SCENARIOS.register(_s.name, _s, type(_s).__doc__.strip().splitlines()[0], tags=("variant",))
# runs that a figure needs and the reproduction's scenario table leaves out (fig. 4-13)
SCENARIOS.register("lift_offset", _sc.LiftOffset(), _sc.LiftOffset.__doc__.strip().splitlines()[0],
                   tags=("figure",))

for _space in (_pt.DEFAULT, _pt.TIMING, _pt.DISTURBANCE, _pt.GENERALIZATION):
    SPACES.register(_space.name, _space, _space.doc, tags=("planar",))


def _dual_panda_space():
    from impact_lfd.dual_panda.perturbations import SPACE

    return SPACE


_space = _dual_panda_space()
SPACES.register(_space.name, _space, _space.doc, tags=("dual_panda",))
