"""Execution scenarios: frozen dataclasses that hold their magnitudes.

Each scenario perturbs the mean demonstrated initial state or adds an
external generalized force (:data:`Disturbance`), and is registered by name
in :data:`impact_lfd.registry.SCENARIOS`. A sweep varies a scenario with
``dataclasses.replace(SCENARIOS.get("disturbed"), force=40.0)``.

The scenarios that ``reproduce`` runs carry the tag ``"reproduce"``; the
earlier variants of ``disturbed`` and ``impact_timing_late`` stay selectable.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.params import Params
from impact_lfd.state import BOX, EE, NQ, Contacts

#: External generalized force of a scenario: (t, contacts) -> (7,) [N, N, N m, N, N, N, N] on
#: q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2]. The end-effector part is added to u on the plant
#: (and logged in ``u``), the box part is applied to the box (``Plant.step(u, f_box)``).
Disturbance = Callable[[float, Contacts], np.ndarray]


@dataclass
class ScenarioSetup:
    """Initial state and optional external input of one scenario.

    ``qd0`` (None: at rest), ``t0`` (the initial state's time [s]) and
    ``initial_mode`` (FREE or LIFT, the detector's mode at t0) default to a
    run that starts at rest in free motion at t = 0.
    """

    q0: np.ndarray
    disturbance: Any = None
    description: str = ""
    qd0: np.ndarray | None = None
    t0: float = 0.0
    initial_mode: tuple[int, int] = (0, 0)


def generalized(box=(0.0, 0.0, 0.0), ee=(0.0, 0.0, 0.0, 0.0)) -> np.ndarray:
    """A (7,) generalized force from its box and end-effector parts."""
    f = np.zeros(NQ)
    f[BOX], f[EE] = box, ee
    return f


def pulse(t0: float, duration: float, force: np.ndarray):
    """A rectangular pulse of the (7,) generalized force ``force`` on [t0, t0 + duration)."""
    force = np.asarray(force, float)
    zero = np.zeros(NQ)

    def disturbance(t: float, c=None) -> np.ndarray:
        return force if t0 <= t < t0 + duration else zero

    return disturbance


class FreeMotionLoad:
    """A steady load on each end effector that lets go when that end effector touches the box.

    ``force`` (4,) [N] is ramped in with a smooth step over ``t_ramp`` from t = 0
    and dropped, for good, on end effector j at the first sample with
    delta_j > 0. Stateful: build one per rollout.
    """

    def __init__(self, force, t_ramp: float):
        self.force = np.asarray(force, float)
        self.t_ramp = float(t_ramp)
        self.released = [False, False]

    def __call__(self, t: float, c) -> np.ndarray:
        touching = c.ee_touching()
        for j in range(2):
            self.released[j] = self.released[j] or bool(touching[j])
        s = min(max(t / self.t_ramp, 0.0), 1.0)
        f = self.force * (s * s * (3.0 - 2.0 * s))
        for j in range(2):
            if self.released[j]:
                f[2 * j:2 * j + 2] = 0.0
        return generalized(ee=f)


class Scenario:
    """Base of the scenarios: ``setup(task, model_ref, params) -> ScenarioSetup``.

    ``task`` is ``demos.task_statistics`` of the demonstrations (mean initial
    state, mean event and contact times, majority corner order); ``model_ref``
    the learned :class:`~impact_lfd.learning.LearnedReference` (needed by the
    scenarios with ``needs_reference``).
    """

    name: ClassVar[str] = "scenario"
    needs_reference: ClassVar[bool] = False

    def setup(self, task: dict[str, Any], model_ref=None, params: Params | None = None) -> ScenarioSetup:
        raise NotImplementedError

    @staticmethod
    def _q0_and_contact(task: dict[str, Any]) -> tuple[np.ndarray, float]:
        return np.array(task["q0_mean"], dtype=float), float(task["events_mean"]["first_ee_contact"])


@dataclass(frozen=True)
class Nominal(Scenario):
    """The mean demonstrated initial state."""

    name: ClassVar[str] = "nominal"

    def setup(self, task, model_ref=None, params=None):
        return ScenarioSetup(self._q0_and_contact(task)[0], None, "the mean demonstrated initial state")


@dataclass(frozen=True)
class Offset(Scenario):
    """The end effectors start offset (figs. 4-11, 4-13).

    Attributes:
        ee_offset: offsets of x_1, y_1, x_2, y_2 [m].
    """

    name: ClassVar[str] = "offset"
    ee_offset: tuple[float, float, float, float] = (-0.02, 0.02, 0.015, -0.015)

    def setup(self, task, model_ref=None, params=None):
        q0, _ = self._q0_and_contact(task)
        q0[EE] += np.array(self.ee_offset)
        return ScenarioSetup(q0, None, f"end effectors start offset by {self.ee_offset} m (x_1, y_1, x_2, y_2)")


class _ContactPulse(Scenario):
    """A rectangular pulse of a generalized force, starting ``lead`` before the mean first contact."""

    lead: float
    duration: float

    def force(self) -> np.ndarray:
        """The (7,) generalized force of the pulse."""
        raise NotImplementedError

    def describe(self) -> str:
        raise NotImplementedError

    def setup(self, task, model_ref=None, params=None):
        if self.needs_reference:
            _need_reference(self, model_ref)
        q0, t_contact = self._q0_and_contact(task)
        return ScenarioSetup(q0, pulse(t_contact - self.lead, self.duration, self.force()), self.describe())


@dataclass(frozen=True)
class Disturbed(_ContactPulse):
    """The box is pushed towards end effector 2 before the first contact.

    The box is not a tracked coordinate in free motion: pushing it moves the
    contact times without adding to either controller's tracking error.

    Attributes:
        push: push on the box along +x [N] (friction is 6.9 N).
        lead: the push starts this long before the mean first contact [s].
        duration: its duration [s].
    """

    name: ClassVar[str] = "disturbed"
    push: float = 30.0
    lead: float = 0.06
    duration: float = 0.04

    def force(self) -> np.ndarray:
        return generalized(box=(self.push, 0.0, 0.0))

    def describe(self) -> str:
        return (f"{self.push:.0f} N push of the box towards end effector 2 for {self.duration * 1e3:.0f} ms, "
                f"from {self.lead * 1e3:.0f} ms before the mean first contact: end effector 2 touches clearly "
                "earlier, end effector 1 later")


@dataclass(frozen=True)
class DisturbedEEPush(_ContactPulse):
    """Both end effectors are pushed towards the box: both contacts come ~30 ms earlier."""

    name: ClassVar[str] = "disturbed_ee_push"
    push: tuple[float, float, float, float] = (30.0, 0.0, -30.0, 0.0)
    lead: float = 0.10
    duration: float = 0.05

    def force(self) -> np.ndarray:
        return generalized(ee=self.push)

    def describe(self) -> str:
        return (f"{self.push[0]:.0f} N push of both end effectors towards the box for "
                f"{self.duration * 1e3:.0f} ms, {self.lead * 1e3:.0f} ms before the mean first contact: both "
                "contacts come clearly (~30 ms) earlier")


@dataclass(frozen=True)
class Reversed(Scenario):
    """Vertical forces tilt the box so that the corners land in the order opposite to the demonstrated majority.

    Attributes:
        force: size of the +- vertical forces on the end effectors [N].
        lead: the pulse starts this long before the mean shelf contact [s].
        duration: its duration [s].
    """

    name: ClassVar[str] = "reversed"
    force: float = 3.0
    lead: float = 0.15
    duration: float = 0.10

    def setup(self, task, model_ref=None, params=None):
        q0, _ = self._q0_and_contact(task)
        t_shelf = float(task["events_mean"]["first_shelf_contact"])
        # press down the side that landed last
        sign = 1.0 if task.get("first_corner_majority") == "right" else -1.0
        f = self.force * np.array([0.0, -sign, 0.0, sign])
        d = pulse(t_shelf - self.lead, self.duration, generalized(ee=f))
        return ScenarioSetup(q0, d, f"vertical forces {f.tolist()} N on the end effectors for "
                                    f"{self.duration * 1e3:.0f} ms, {self.lead * 1e3:.0f} ms before the "
                                    "mean shelf contact: tilts the box so that the corners land in the opposite "
                                    "order from the demonstrated majority")


def _need_reference(sc: Scenario, model_ref) -> None:
    if model_ref is None:
        raise InputError(f"scenario {sc.name!r} is placed from the learned reference: pass model_ref")


@dataclass(frozen=True)
class ImpactTimingEarly(Scenario):
    """The box is moved towards end effector 1 so that the first contact comes ``shift`` early.

    Its left side is placed where end effector 1's learned (extended,
    impact-free) reference is ``shift`` before the demonstrated mean first
    contact t_0^1: end effector 1 touches first, at about that time.
    """

    name: ClassVar[str] = "impact_timing_early"
    needs_reference: ClassVar[bool] = True
    shift: float = 0.03

    def setup(self, task, model_ref=None, params=None):
        _need_reference(self, model_ref)
        params = params or Params()
        q0, t_contact = self._q0_and_contact(task)
        x_side = float(model_ref.q_ref(t_contact - self.shift, 0)[0])
        w = params.model.w_b
        dx = q0[0] - (x_side + w / 2)
        q0[0] = x_side + w / 2
        return ScenarioSetup(q0, None, f"box moved by {-dx * 1e3:+.1f} mm towards end effector 1: the first "
                                       f"contact comes {self.shift * 1e3:.0f} ms before the demonstrated "
                                       "mean first contact")


def late_load(model_ref, t_contact: float, params: Params, shift: float = 0.03) -> np.ndarray:
    """The outward load (4,) [N] of ``impact_timing_late``.

    A steady force F on an end effector that the QP does not model settles,
    under the task-space PD law (4-30), to a steady lag e = F / (m k_p) behind
    the reference with no velocity error. A lag of v_j * shift, with v_j the
    learned reference's inward speed of end effector j at the mean first
    contact, delays its contact by ``shift``: F_j = m_j k_p v_j shift, outwards.
    """
    mp, kp = params.model, params.controller.kp
    qd = model_ref.qd_ref(t_contact, 0)
    v1, v2 = abs(float(qd[0])), abs(float(qd[2]))
    return np.array([-mp.m_1 * kp * v1 * shift, 0.0, mp.m_2 * kp * v2 * shift, 0.0])


@dataclass(frozen=True)
class ImpactTimingLate(Scenario):
    """A steady load that the controller does not model holds each end effector ``shift`` behind its reference.

    Moving the box sideways cannot delay the first contact (the other end
    effector then hits earlier). The load (:func:`late_load`) is ramped in
    over ``ramp`` and lets go at each end effector's contact, so the grasp is
    the controller's alone.
    """

    name: ClassVar[str] = "impact_timing_late"
    needs_reference: ClassVar[bool] = True
    shift: float = 0.03
    ramp: float = 0.10

    def setup(self, task, model_ref=None, params=None):
        _need_reference(self, model_ref)
        params = params or Params()
        q0, t_contact = self._q0_and_contact(task)
        f = late_load(model_ref, t_contact, params, self.shift)
        return ScenarioSetup(q0, FreeMotionLoad(f, self.ramp),
                             f"outward loads of {abs(f[0]):.1f} N and {abs(f[2]):.1f} N on the end effectors "
                             f"(ramped in over {self.ramp * 1e3:.0f} ms, each released at its end "
                             f"effector's contact) hold them {self.shift * 1e3:.0f} ms behind their "
                             "references: both contacts come ~30 ms later")


@dataclass(frozen=True)
class ImpactTimingLatePulse(_ContactPulse):
    """The earlier variant of ``impact_timing_late``: a pull of both end effectors away from the box."""

    name: ClassVar[str] = "impact_timing_late_pulse"
    needs_reference: ClassVar[bool] = True
    pull: tuple[float, float, float, float] = (-40.0, 0.0, 40.0, 0.0)
    lead: float = 0.08
    duration: float = 0.06

    def force(self) -> np.ndarray:
        return generalized(ee=self.pull)

    def describe(self) -> str:
        return (f"{abs(self.pull[0]):.0f} N pull of both end effectors away from the box for "
                f"{self.duration * 1e3:.0f} ms, {self.lead * 1e3:.0f} ms before the mean first contact: both "
                "contacts come ~30 ms later")


@dataclass(frozen=True)
class LiftOffset(Scenario):
    """RS starts in the lifting mode, grasped, with the box offset from its reference (fig. 4-13).

    Section 4-6: "to show the tracking performance of the QP controller in this
    mode, the system is initiated in this mode with an offset"; the thesis does
    not say which offset. Here the run starts at the demonstrated mean grasp
    time t_1^0 (``events_mean["grasp_complete"]``), at rest, in LIFT, the box at
    the learned mode-1 mean q_ref(t_1^0, 1) (3-12) plus ``box_offset``, the end
    effectors at their mean demonstrated box-frame positions at the grasp
    (``task["ee_in_box_grasp_mean"]``), so the grasp moves with the box. t_1^0
    is rounded to the control period ``sim.dt``.

    Attributes:
        box_offset: offsets of x_b, y_b [m] and theta_b [rad] from the reference.
    """

    name: ClassVar[str] = "lift_offset"
    needs_reference: ClassVar[bool] = True
    box_offset: tuple[float, float, float] = (0.02, 0.02, 0.02)

    def setup(self, task, model_ref=None, params=None):
        from impact_lfd.kinematics import R_AB
        from impact_lfd.log import LIFT

        _need_reference(self, model_ref)
        ee_b = task.get("ee_in_box_grasp_mean")
        if ee_b is None:
            raise InputError("scenario 'lift_offset' needs the grasp placement of the demonstrations: re-run "
                             "'impact-lfd learn'")
        dt = (params or Params()).sim.dt
        t0 = round(float(task["events_mean"]["grasp_complete"]) / dt) * dt     # on the sample grid
        q0 = np.zeros(NQ)
        q0[BOX] = np.asarray(model_ref.q_ref(t0, 1), dtype=float) + np.asarray(self.box_offset)
        R = R_AB(q0[2])
        q0[EE] = np.concatenate([q0[:2] + R @ np.asarray(ee_b[0:2]), q0[:2] + R @ np.asarray(ee_b[2:4])])
        return ScenarioSetup(q0, None, f"starts grasped in the lifting mode at the mean grasp time "
                                       f"t = {t0:.3f} s, at rest, the box offset by {self.box_offset} (x_b [m], "
                                       "y_b [m], theta_b [rad]) from its learned reference",
                             t0=t0, initial_mode=LIFT)


def scenario_setup(scenario, task: dict[str, Any], model_ref=None, params: Params | None = None) -> ScenarioSetup:
    """Initial state and disturbance of ``scenario`` (a registered name or a :class:`Scenario`)."""
    from impact_lfd.registry import SCENARIOS

    sc = SCENARIOS.get(scenario) if isinstance(scenario, str) else scenario
    if not isinstance(sc, Scenario):
        raise InputError(f"a scenario must be a registered name or a Scenario, got {scenario!r}")
    return sc.setup(task, model_ref, params or Params())
