"""Multiscale hybrid time (t, i, k) and the event detector (sections 2-1-2, 4-3-5).

The task's modes, as (i, k) with i the macro and k the micro event counter
(:data:`impact_lfd.log.MODES`):

=========  ======  =====================================  ===========================
mode       (i, k)  enters when (thesis eq.)                 event (name in log.EVENTS)
=========  ======  =====================================  ===========================
FREE       (0, 0)  start
IMPACT1    (0, 1)  delta_1 > 0 or delta_2 > 0 (4-25)       t_0^1 ``first_ee_contact``
LIFT       (1, 0)  delta_1 > 0 and delta_2 > 0 and         t_1^0 ``grasp_complete``
                   t > t_init,0^2 + Delta_im (4-26)
IMPACT2    (1, 1)  shelf delta_3 > 0 or delta_4 > 0 (4-27)  t_1^1 ``first_shelf_contact``
DONE       (2, 0)  shelf delta_3 > 0 and delta_4 > 0 and    t_2^0 ``placed``
                   t > t_init,1^2 + Delta_im (4-28)
=========  ======  =====================================  ===========================

Rules the thesis leaves open, decided here:

* Only forward transitions; DONE is absorbing.
* ``t_init`` (t_init,0^2 or t_init,1^2) is the start of the current run of
  samples in which BOTH contacts are positive. If either goes back to
  <= 0 before Delta_im has elapsed (a bounce), ``t_init`` is reset and the
  next simultaneous contact starts a new wait. The mode itself does not fall
  back: an impact phase lasts until both contacts are held for Delta_im,
  even if the first contact was lost meanwhile.
* "t > t_init + Delta_im" is evaluated as ``t - t_init > Delta_im + 1e-9 s``
  so that float rounding of sampled times cannot move the switch by a
  sample; with dt = 1 ms and Delta_im = 20 ms the switch happens at the
  sample t_init + 21 ms.
* ``first_ee`` / ``first_corner``: the contact positive at the entering
  sample; if both are, the one with the larger indentation (ties: "left").
* Corner contacts count only against the SHELF (``on_shelf``): the box rests
  on the floor at the start of lifting, and a corner still on the floor must
  not fire ``first_shelf_contact``. A positive shelf indentation whose
  corner is over the shelf (x >= x_shelf, eqs. 4-9, 4-10) counts, whatever
  the height it came from.
* End-effector contacts count only while the end effector is level with its
  side of the box (``Contacts.ee_alongside``: |^B y_j| <= h_b / 2 +
  ee_radius), as corner contacts count only against the shelf. The
  indentations (4-6, 4-7) measure the distance to the side's *line*: an end
  effector above the box, past that line, reads delta > 0 with no contact.
  A controller that holds the grasp never gets there; a time-indexed baseline
  that lost the box does, and fired phantom events before this rule.
* The entering sample belongs to the new mode: ``update`` returns the mode
  AT time t, and the event time is that sample's t.
* A run may start in LIFT (``initial_mode``; the thesis's fig. 4-13 starts
  "in this mode with an offset"): the grasp then happened at or before the
  first update, so ``first_ee_contact`` and ``grasp_complete`` are that
  update's t and ``first_ee`` stays None.

The tracker is a small pure state machine: it sees only indentations and the
``on_shelf`` flags, so synthetic contact sequences (or a kinematics-only
impact detector) can drive it through :meth:`ModeTracker.update_flags`.
"""

from __future__ import annotations

import math

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.log import DONE, EVENTS, FREE, IMPACT1, IMPACT2, LIFT
from impact_lfd.params import Params
from impact_lfd.state import Contacts

#: the modes a run can start in (``ModeTracker(initial_mode=...)``)
START_MODES: tuple[tuple[int, int], ...] = (FREE, LIFT)

# tolerance on "t > t_init + Delta_im" [s]
_T_TOL = 1e-9

# contact indices (state.CONTACT_NAMES)
_EE1, _EE2, _C3, _C4 = 0, 1, 2, 3


def _which(d_left: float, d_right: float) -> str:
    """'left' or 'right': the positive one, or the larger if both are."""
    if d_left > 0 and d_right > 0:
        return "left" if d_left >= d_right else "right"
    return "left" if d_left > 0 else "right"


class ModeTracker:
    """Hybrid time (i, k) and event times from the contact readout (the ``contact`` detector).

    Args:
        params: uses ``params.controller.delta_im`` (Delta_im [s]).
        initial_mode: the mode at the first update, FREE (default) or LIFT, the
            two modes a run can start in (the impact phases are entered by
            events only).

    Attributes:
        mode: current mode (i, k), one of :data:`impact_lfd.log.MODES`.
        events: event name -> time [s], NaN until it happens.
        first_ee: "left" (end effector 1) or "right" (2), None before contact.
        first_corner: "left" (p_3) or "right" (p_4), None before shelf contact.
        t_mode_start: time the current mode was entered [s] (for the initial
            mode the first update's t; NaN before any update).
        t_init: start of the current run of simultaneous contacts in an
            impact phase (t_init,0^2 or t_init,1^2) [s], or None.
        delta_im: Delta_im [s].
    """

    name = "contact"

    def __init__(self, params: Params, initial_mode: tuple[int, int] = FREE):
        self.delta_im = float(params.controller.delta_im)
        initial_mode = tuple(initial_mode)
        if initial_mode not in START_MODES:
            raise InputError(f"initial mode {initial_mode}; a run starts in FREE {FREE} or LIFT {LIFT}")
        self.initial_mode: tuple[int, int] = initial_mode
        self.reset()

    def reset(self) -> None:
        """Back to the initial mode (FREE unless given) with no events."""
        self.mode: tuple[int, int] = self.initial_mode
        self.events: dict[str, float] = {e: math.nan for e in EVENTS}
        self.first_ee: str | None = None
        self.first_corner: str | None = None
        self.t_mode_start: float = math.nan
        self.t_init: float | None = None

    # -- hybrid time ---------------------------------------------------------
    @property
    def i(self) -> int:
        """Macro event counter i."""
        return self.mode[0]

    @property
    def k(self) -> int:
        """Micro event counter k."""
        return self.mode[1]

    @property
    def done(self) -> bool:
        return self.mode == DONE

    @property
    def in_impact_phase(self) -> bool:
        """True in IMPACT1 or IMPACT2 (the feedforward-only modes, eqs. 4-14, 4-24)."""
        return self.mode in (IMPACT1, IMPACT2)

    # -- updates -------------------------------------------------------------
    def observe(self, t: float, q, qd, contacts: Contacts, u=None) -> tuple[int, int]:
        """The detector protocol (:class:`impact_lfd.detectors.ImpactDetector`): uses the contacts only."""
        return self.update_flags(t, contacts.delta, contacts.on_shelf, contacts.ee_alongside)

    def update(self, t: float, contacts: Contacts) -> tuple[int, int]:
        """Advance with the contact readout at time t; returns the mode at t.

        Call once per control step with increasing t.
        """
        return self.update_flags(t, contacts.delta, contacts.on_shelf, contacts.ee_alongside)

    def update_flags(self, t: float, delta, on_shelf, ee_alongside=None) -> tuple[int, int]:
        """As :meth:`update`, from raw arrays.

        Args:
            t: time [s].
            delta: indentations delta_1..delta_4, shape (4,) [m]; > 0 is contact.
            on_shelf: per contact, whether the shelf is the active surface,
                shape (4,) bool (only entries 2, 3 are used).
            ee_alongside: per end effector, whether it is level with its side,
                shape (2,) bool; None: both are.
        """
        t = float(t)
        d = np.asarray(delta, dtype=float).tolist()       # floats (the loop's arrays: one call each)
        d1, d2 = d[_EE1], d[_EE2]
        if ee_alongside is not None:
            # an end effector above or below the box is in no contact, whatever its delta
            al = np.asarray(ee_alongside, dtype=bool).tolist()
            d1, d2 = (d1 if al[0] else min(d1, 0.0)), (d2 if al[1] else min(d2, 0.0))
        sh = np.asarray(on_shelf, dtype=bool).tolist()
        # shelf indentations: a corner on the floor counts as no shelf contact
        d3 = d[_C3] if sh[_C3] else 0.0
        d4 = d[_C4] if sh[_C4] else 0.0
        if math.isnan(self.t_mode_start):
            self.t_mode_start = t
            if self.mode == LIFT:                                    # started grasped
                self.events["first_ee_contact"] = self.events["grasp_complete"] = t

        m = self.mode
        if m == FREE:
            if d1 > 0 or d2 > 0:                                     # eq. (4-25)
                self.first_ee = _which(d1, d2)
                self._enter(IMPACT1, "first_ee_contact", t)
                self._track_both(t, d1, d2)
        elif m == IMPACT1:
            if self._track_both(t, d1, d2):                          # eq. (4-26)
                self._enter(LIFT, "grasp_complete", t)
        elif m == LIFT:
            if d3 > 0 or d4 > 0:                                     # eq. (4-27)
                self.first_corner = _which(d3, d4)
                self._enter(IMPACT2, "first_shelf_contact", t)
                self._track_both(t, d3, d4)
        elif m == IMPACT2:
            if self._track_both(t, d3, d4):                          # eq. (4-28)
                self._enter(DONE, "placed", t)
        return self.mode

    # -- internals -----------------------------------------------------------
    def _enter(self, mode: tuple[int, int], event: str, t: float) -> None:
        self.mode = mode
        self.events[event] = t
        self.t_mode_start = t
        self.t_init = None

    def _track_both(self, t: float, da: float, db: float) -> bool:
        """Update t_init for the pair (da, db); True once both held > Delta_im."""
        if da > 0 and db > 0:
            if self.t_init is None:
                self.t_init = t
            return t - self.t_init > self.delta_im + _T_TOL
        self.t_init = None
        return False

    def summary(self) -> dict:
        """JSON-able state: mode, events (None for missing), first_ee, first_corner."""
        return {"mode": list(self.mode),
                "events": {k: (None if math.isnan(v) else v) for k, v in self.events.items()},
                "first_ee": self.first_ee, "first_corner": self.first_corner}

    def __repr__(self) -> str:
        return f"ModeTracker(mode={self.mode}, first_ee={self.first_ee}, first_corner={self.first_corner})"
