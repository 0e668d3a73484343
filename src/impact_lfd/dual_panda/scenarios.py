"""Scenarios of the ``dual_panda`` task, as the planar task's (:mod:`impact_lfd.scenarios`).

Each scenario is a frozen dataclass holding its magnitudes; ``setup(params, learned, model)`` gives a
:class:`PandaSetup`: the initial state, the disturbance ``(t, contacts) -> (box wrench, plate wrenches)``
(world frame) and a one-line description. The learned model supplies the demonstrations' mean event
times and the learned plate speeds.

=====================  ==============================================================================
name                   what changes
=====================  ==============================================================================
nominal                nothing: the nominal initial state
offset                 the plates start offset from the nominal start (along x and z)
disturbed              the box is pushed along +y (towards plate l) before the first contact
impact_timing_early    the box is moved towards plate l: its contact comes ``shift`` early
impact_timing_late     a steady outward load, unknown to the controller, holds each plate ``shift``
                       behind its reference; it lets go at the plate's contact
plates_reversed        the box is moved towards plate r: r touches first (the demonstrations touch in
                       the same sample, l with the larger force)
corners_reversed       a pitching torque on the box before the shelf contact lowers its far half:
                       the far half lands first (the demonstrations land on both halves in the same
                       sample, the near half with the larger force)
=====================  ==============================================================================

The reversed scenarios check the order they produce: :func:`~impact_lfd.dual_panda.scripted.contact_order`
reports ``first_plate`` and ``first_edge`` of every run.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.robot import PandaRobot, solve_ik
from impact_lfd.dual_panda.scripted import initial_state, plate_targets
from impact_lfd.errors import InputError
from impact_lfd.state import State

__all__ = ["PandaSetup", "PandaScenario", "Nominal", "Offset", "Disturbed", "ImpactTimingEarly",
           "ImpactTimingLate", "PlatesReversed", "CornersReversed", "SCENARIOS", "scenario"]


@dataclass
class PandaSetup:
    initial: State
    disturbance: Callable[[float, Any], tuple] | None
    description: str


def _box_pulse(t0: float, duration: float, wrench) -> Callable:
    w = np.asarray(wrench, dtype=float)

    def f(t, contacts):
        return (w if t0 <= t < t0 + duration else None), None
    return f


class PandaScenario:
    name: ClassVar[str] = "scenario"

    def setup(self, params: DualPandaParams, learned, model) -> PandaSetup:
        raise NotImplementedError


@dataclass(frozen=True)
class Nominal(PandaScenario):
    name: ClassVar[str] = "nominal"

    def setup(self, params, learned, model):
        return PandaSetup(initial_state(params, model), None, "the nominal initial state")


@dataclass(frozen=True)
class Offset(PandaScenario):
    """The plates start offset (IK of the offset start poses). ``offset``: per plate (dx, dz) [m]."""

    name: ClassVar[str] = "offset"
    offset: tuple[tuple[float, float], tuple[float, float]] = ((0.02, 0.015), (-0.015, -0.02))

    def setup(self, params, learned, model):
        s0 = initial_state(params, model)
        targets = [(p + np.array([dx, 0.0, dz]), R)
                   for (p, R), (dx, dz) in zip(plate_targets(params, params.script.gap), self.offset, strict=True)]
        q = solve_ik(model, s0.q, targets)
        return PandaSetup(State(q, np.zeros(model.nv), 0.0), None,
                          f"plates start offset by (dx, dz) {self.offset} m from the nominal start")


def _box_moved(params, model, dy: float) -> State:
    s0 = initial_state(params, model)
    q = s0.q.copy()
    q[PandaRobot(params, model).box_qadr + 1] += dy
    return State(q, s0.qd, 0.0)


def _plate_speed(learned, t: float, k: int) -> float:
    """Learned plate k's speed along its normal at t [m/s] (the free-motion ProMP's mean velocity)."""
    v = learned.free.velocity(min(max(t, learned.free.t_bw), learned.free.t_fw))
    return abs(float(v[6 * k + 1]))             # the plates approach along y


@dataclass(frozen=True)
class Disturbed(PandaScenario):
    """A push of the box along +y (towards plate l) before the first contact (the planar ``disturbed``)."""

    name: ClassVar[str] = "disturbed"
    push: float = 30.0          # [N] (the table's friction on the box is mu m_b g = 9.8 N)
    lead: float = 0.06          # the push starts this long before the mean first contact [s]
    duration: float = 0.04      # [s]

    def setup(self, params, learned, model):
        t_c = learned.events_mean["first_plate_contact"]
        return PandaSetup(initial_state(params, model),
                          _box_pulse(t_c - self.lead, self.duration, [0.0, self.push, 0.0, 0.0, 0.0, 0.0]),
                          f"{self.push:.0f} N push of the box towards plate l for {self.duration * 1e3:.0f} ms, "
                          f"from {self.lead * 1e3:.0f} ms before the mean first contact")


@dataclass(frozen=True)
class ImpactTimingEarly(PandaScenario):
    """The box moved towards plate l by its learned speed times ``shift``: l touches ``shift`` early."""

    name: ClassVar[str] = "impact_timing_early"
    shift: float = 0.03

    def setup(self, params, learned, model):
        t_c = learned.events_mean["first_plate_contact"]
        dy = _plate_speed(learned, t_c, 0) * self.shift
        return PandaSetup(_box_moved(params, model, dy), None,
                          f"box moved {dy * 1e3:+.1f} mm towards plate l: its contact comes about "
                          f"{self.shift * 1e3:.0f} ms before the mean first contact")


@dataclass(frozen=True)
class PlatesReversed(PandaScenario):
    """The box moved towards plate r so that r touches first (aimed at ``shift`` before l; the demonstrations
    touch in the same sample, l with the larger force). Each plate's contact moves by about ``shift / 2``."""

    name: ClassVar[str] = "plates_reversed"
    shift: float = 0.015

    def setup(self, params, learned, model):
        t_c = learned.events_mean["first_plate_contact"]
        dy = -_plate_speed(learned, t_c, 1) * self.shift / 2
        return PandaSetup(_box_moved(params, model, dy), None,
                          f"box moved {dy * 1e3:+.1f} mm towards plate r (aimed at r touching "
                          f"{self.shift * 1e3:.0f} ms before l; the measured lead is in contact_order)")


@dataclass(frozen=True)
class ImpactTimingLate(PandaScenario):
    """A steady outward load on each plate, unknown to the controller, released at the plate's contact.

    Under the task-space PD law an unmodelled wrench w on a plate settles to a lag ``e = a / kp`` with
    ``a = Lambda^-1 w`` (Lambda the plate's operational-space inertia at the start): the load
    ``w = Lambda [kp v shift n_out; 0]``, v the learned speed at the mean first contact, delays each
    contact by about ``shift``. It ramps in over ``ramp`` from the start (the planar ``impact_timing_late``).
    """

    name: ClassVar[str] = "impact_timing_late"
    shift: float = 0.03
    ramp: float = 0.1

    def setup(self, params, learned, model):
        s0 = initial_state(params, model)
        robot = PandaRobot(params, model)
        ctx = robot.new_context()
        robot.update(ctx, 0.0, s0.q, s0.qd)
        t_c = learned.events_mean["first_plate_contact"]
        arms = robot.arms
        Minv = np.linalg.inv(ctx.M[arms, arms])
        loads = np.zeros((2, 6))
        for k in range(2):
            J = ctx.J[k][:, arms]
            Lam = np.linalg.inv(J @ Minv @ J.T)
            a = np.zeros(6)
            a[:3] = -params.controller.kp * _plate_speed(learned, t_c, k) * self.shift * ctx.R[k][:, 2]
            loads[k] = Lam @ a
        f_min = params.controller.contact_force_min
        released = [False, False]
        ramp = self.ramp

        def f(t, contacts):
            on = contacts.touching(f_min)
            out = np.zeros((2, 6))
            for k in range(2):
                released[k] = released[k] or bool(on[k])
                if not released[k]:
                    out[k] = loads[k] * min(1.0, t / ramp)
            return None, out
        return PandaSetup(s0, f, f"outward loads {np.round(np.linalg.norm(loads[:, :3], axis=1), 1).tolist()} N "
                                 f"on the plates hold each about {self.shift * 1e3:.0f} ms behind its "
                                 "reference; released at its contact")


@dataclass(frozen=True)
class CornersReversed(PandaScenario):
    """A pitching torque on the box before the mean shelf contact lowers its far half: it lands first."""

    name: ClassVar[str] = "corners_reversed"
    torque: float = 1.0         # about +y (lowers the +x half) [N m] (1.5 N m: the normal force dips to 6 N)
    lead: float = 0.15          # starts this long before the mean shelf contact [s]
    duration: float = 0.1       # [s]

    def setup(self, params, learned, model):
        t_s = learned.events_mean["first_shelf_contact"]
        return PandaSetup(initial_state(params, model),
                          _box_pulse(t_s - self.lead, self.duration, [0.0, 0.0, 0.0, 0.0, self.torque, 0.0]),
                          f"{self.torque:.1f} N m pitching torque on the box for {self.duration * 1e3:.0f} ms, "
                          f"{self.lead * 1e3:.0f} ms before the mean shelf contact: the far half lands first")


SCENARIOS: dict[str, PandaScenario] = {s.name: s for s in (Nominal(), Offset(), Disturbed(), ImpactTimingEarly(),
                                                            ImpactTimingLate(), PlatesReversed(),
                                                            CornersReversed())}


def scenario(name: str) -> PandaScenario:
    if name not in SCENARIOS:
        raise InputError(f"unknown dual_panda scenario {name!r}; valid: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
