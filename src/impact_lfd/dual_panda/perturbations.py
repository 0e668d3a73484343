"""The perturbation space of ``impact-lfd sweep --task dual_panda``: knobs, the space, one perturbed run.

The knobs (:data:`KNOBS`) and the registered space ``dual_panda`` (:data:`SPACE`, all knobs at once) take
their ranges from this task's scenarios (:mod:`impact_lfd.dual_panda.scenarios`, the frozen dataclasses
that hold the magnitudes), each +-, and from :class:`~impact_lfd.dual_panda.params.PandaSweepParams` for
the two no scenario sets:

=================  ======================================================================================
knob               range and what it does
=================  ======================================================================================
plate_{l,r}_d{x,z}_mm  +- the largest offset of ``offset``: each plate's start pose moved (IK)
box_dx_mm          +- ``PandaSweepParams.box_dx_mm``: the box starts offset along x (along the plates' faces)
timing_ms          -``impact_timing_early.shift`` .. +``impact_timing_late.shift``: < 0 the box is moved
                   towards plate l by its learned speed x |offset| (plate l touches that early), > 0 the
                   lag load of ``impact_timing_late`` holds both plates that far behind their references
push_N             +- ``disturbed.push``: the push on the box along +y (``disturbed``'s lead and duration)
pitch_Nm           +- ``corners_reversed.torque``: the pitching torque before the shelf contact (its lead
                   and duration)
friction_pct       +- ``PandaSweepParams.friction_pct``: mu of every contact pair (the plant only: the
                   controllers' wrench cone keeps ``controller.mu_assumed``)
=================  ======================================================================================

A perturbation is a frozen :class:`Perturbed` scenario composed from the scenarios, so a sweep runs the
same physics as ``execute --task dual_panda``. The sweep's row (:func:`run_job`) is the planar sweep's:
``mismatch_ms`` is the run's first plate contact minus the demonstrations' mean first plate contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from impact_lfd.dual_panda import scenarios as S
from impact_lfd.dual_panda.params import PandaSweepParams
from impact_lfd.perturbations import Knob, Space
from impact_lfd.state import State

__all__ = ["KNOBS", "SPACE", "Perturbed", "build_run", "run_perturbed", "run_job", "load_model_only",
           "CONTROLLERS"]

KNOBS: dict[str, Knob] = {k.name: k for k in (
    Knob("plate_l_dx_mm", "mm", "initial x offset of plate l's start pose (IK)"),
    Knob("plate_l_dz_mm", "mm", "initial z offset of plate l's start pose (IK)"),
    Knob("plate_r_dx_mm", "mm", "initial x offset of plate r's start pose (IK)"),
    Knob("plate_r_dz_mm", "mm", "initial z offset of plate r's start pose (IK)"),
    Knob("box_dx_mm", "mm", "initial x offset of the box on the table (along the plates' faces)"),
    Knob("timing_ms", "ms", "impact-timing offset: < 0 the box is moved towards plate l (it touches that early), "
                            "> 0 a lag load holds both plates that far behind their references"),
    Knob("push_N", "N", "push on the box along +y (towards plate l), disturbed's lead and duration"),
    Knob("pitch_Nm", "N m", "pitching torque on the box before the shelf contact, corners_reversed's lead and "
                            "duration"),
    Knob("friction_pct", "%", "friction change of every contact pair (plant only; the controllers' cone keeps "
                              "mu_assumed)"),
)}

#: the controllers of a dual-Panda sweep (and their order)
CONTROLLERS = ("rs", "classical_interim", "classical")


def _space(sp: PandaSweepParams | None = None) -> Space:
    sp = sp or PandaSweepParams()
    off = 1e3 * max(abs(x) for p in S.Offset().offset for x in p)
    push, pitch = S.Disturbed().push, S.CornersReversed().torque
    return Space(
        "dual_panda",
        f"dual_panda task: plate start offsets +-{off:g} mm, box x offset +-{sp.box_dx_mm:g} mm, impact timing "
        f"{-1e3 * S.ImpactTimingEarly().shift:+g}..{1e3 * S.ImpactTimingLate().shift:+g} ms, push +-{push:g} N, "
        f"pitching torque +-{pitch:g} N m, friction +-{sp.friction_pct:g} %, all at once",
        tuple((k, -off, off) for k in ("plate_l_dx_mm", "plate_l_dz_mm", "plate_r_dx_mm", "plate_r_dz_mm"))
        + (("box_dx_mm", -sp.box_dx_mm, sp.box_dx_mm),
           ("timing_ms", -1e3 * S.ImpactTimingEarly().shift, 1e3 * S.ImpactTimingLate().shift),
           ("push_N", -push, push), ("pitch_Nm", -pitch, pitch),
           ("friction_pct", -sp.friction_pct, sp.friction_pct)),
        family="dual_panda")


#: the registered space ``dual_panda`` (:data:`impact_lfd.registry.SPACES`)
SPACE = _space()


@dataclass(frozen=True)
class Perturbed(S.PandaScenario):
    """One perturbation, composed from the scenarios of this task.

    Attributes:
        plate_offset: per plate (dx, dz) of its start pose [m] (``offset``).
        box_dx: added to the box's initial x [m].
        timing_shift: < 0 ``impact_timing_early`` with shift -timing_shift, > 0 ``impact_timing_late`` with
            shift timing_shift [s], 0 neither.
        push: ``disturbed``'s push [N]; pitch: ``corners_reversed``'s torque [N m] (0: none).
    """

    name: ClassVar[str] = "perturbed"
    plate_offset: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 0.0), (0.0, 0.0))
    box_dx: float = 0.0
    timing_shift: float = 0.0
    push: float = 0.0
    pitch: float = 0.0

    def setup(self, params, learned, model):
        from impact_lfd.dual_panda.robot import PandaRobot

        if self.timing_shift > 0:
            base = replace(S.ImpactTimingLate(), shift=self.timing_shift).setup(params, learned, model)
        elif self.timing_shift < 0:
            base = replace(S.ImpactTimingEarly(), shift=-self.timing_shift).setup(params, learned, model)
        else:
            base = S.Nominal().setup(params, learned, model)
        q = np.array(base.initial.q, float)
        b = PandaRobot(params, model).box_qadr
        desc = [base.description]
        if any(x for p in self.plate_offset for x in p):
            arms = np.array(S.Offset(offset=self.plate_offset).setup(params, learned, model).initial.q, float)
            arms[b:b + 7] = q[b:b + 7]               # the box as the timing put it, the arms at the offset IK
            q = arms
            desc.append(f"plates start offset by (dx, dz) "
                        f"{tuple(tuple(round(1e3 * x, 1) for x in p) for p in self.plate_offset)} mm")
        if self.box_dx:
            q[b] += self.box_dx
            desc.append(f"box x offset {1e3 * self.box_dx:+.1f} mm")
        parts = [base.disturbance] if base.disturbance is not None else []
        if self.push:
            d = replace(S.Disturbed(), push=self.push).setup(params, learned, model)
            parts.append(d.disturbance)
            desc.append(f"{self.push:+.1f} N push on the box")
        if self.pitch:
            d = replace(S.CornersReversed(), torque=self.pitch).setup(params, learned, model)
            parts.append(d.disturbance)
            desc.append(f"{self.pitch:+.2f} N m pitching torque")
        return S.PandaSetup(State(q, np.zeros_like(base.initial.qd), 0.0), _summed(parts), "; ".join(desc))


def _summed(parts):
    """The sum of disturbances ``(t, contacts) -> (box wrench or None, plate wrenches or None)`` (None: none)."""
    if not parts:
        return None
    if len(parts) == 1:
        return parts[0]

    def f(t, contacts):
        box, plates = None, None
        for p in parts:                          # every part is called each step (they may hold state)
            bw, pw = p(t, contacts)
            if bw is not None:
                box = np.asarray(bw, float) if box is None else box + bw
            if pw is not None:
                plates = np.asarray(pw, float) if plates is None else plates + pw
        return box, plates
    return f


def build_run(values: dict[str, float], params):
    """(the :class:`Perturbed` scenario, the plant's parameters) of the perturbation ``values`` (knob -> value)."""
    from impact_lfd.perturbations import check_knobs

    check_knobs(list(values), "perturbation", "dual_panda")
    g = values.get
    sc = Perturbed(plate_offset=((1e-3 * g("plate_l_dx_mm", 0.0), 1e-3 * g("plate_l_dz_mm", 0.0)),
                                 (1e-3 * g("plate_r_dx_mm", 0.0), 1e-3 * g("plate_r_dz_mm", 0.0))),
                   box_dx=1e-3 * g("box_dx_mm", 0.0), timing_shift=1e-3 * g("timing_ms", 0.0),
                   push=float(g("push_N", 0.0)), pitch=float(g("pitch_Nm", 0.0)))
    if g("friction_pct"):
        params = params.replace(contact=params.contact.replace(mu=params.contact.mu * (1 + 1e-2 * g("friction_pct"))))
    return sc, params


def run_perturbed(learned, params, values: dict[str, float], controller: str = "rs", solver: str | None = None):
    """One execution of a learned dual-Panda model under the perturbation ``values``; returns the run.

    The controllers read no contact parameter (their wrench cone has ``controller.mu_assumed``), so the
    friction change acts on the plant only.
    """
    from impact_lfd.dual_panda.learning import run_controller
    from impact_lfd.dual_panda.model import build_model

    sc, plant_params = build_run(values, params)
    setup = sc.setup(params, learned, build_model(params))
    run = run_controller(plant_params, learned, controller, solver, initial=setup.initial,
                         disturbance=setup.disturbance)
    run.metrics["scenario"] = "perturbed"
    run.metrics["scenario_description"] = setup.description
    return run


def load_model_only(path):
    """A dual-Panda model file -> (learned, params) (:func:`impact_lfd.dual_panda.commands.load_model`)."""
    from impact_lfd.dual_panda.commands import load_model

    return load_model(path)


def _finite(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def run_job(blob, spec: dict[str, Any]) -> dict[str, Any]:
    """Worker: one run of a dual-Panda sweep (a perturbation with one controller); its row. Never raises.

    The row is the planar sweep's (:func:`impact_lfd.sweep.run_job`); its ``metrics`` hold the run's
    metrics with the planar ``peak_error_near_impacts`` {position, velocity} beside them.
    """
    from impact_lfd.executors import load_blob
    from impact_lfd.sweep import run_row

    def run():
        learned, params = load_blob(blob, loader=load_model_only)
        r = run_perturbed(learned, params, spec["perturbation"], spec["controller"])
        m = {k: _finite(v) for k, v in r.metrics.items()}
        m["events"] = {e: _finite(float(v)) for e, v in r.events.items()}
        m["peak_error_near_impacts"] = {"position": m.get("peak_position_error_near_impacts_m"),
                                        "velocity": m.get("peak_velocity_error_near_impacts_mps")}
        m.update(success=bool(r.success), failure=r.reason)
        t, t0c = m["events"].get("first_plate_contact"), (learned.events_mean or {}).get("first_plate_contact")
        return dict(mismatch_ms=None if t is None or t0c is None else 1e3 * (t - t0c), success=bool(r.success),
                    failure=r.reason, metrics=m)

    return run_row(spec, run)



def _sweep_task():
    from impact_lfd.sweep import SweepTask

    return SweepTask("dual_panda", run_job, load_model_only, CONTROLLERS, detectors=False)


#: what :func:`impact_lfd.sweep.sweep` runs a ``dual_panda`` space with
SWEEP_TASK = _sweep_task()
