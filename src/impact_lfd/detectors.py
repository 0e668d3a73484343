"""Impact detectors: what turns a rollout's observations into the hybrid time (i, k) and its events.

The rollout injects one detector (``rollout(..., detector=...)``); the
controllers read its ``mode`` and ``events``. A detector implements
:class:`ImpactDetector`:

* ``reset()`` -- back to FREE with no events;
* ``observe(t, q, qd, contacts, u) -> (i, k)`` -- called once per control
  step with increasing t: the state, the contact readout of the step, and the
  input applied over the previous period (None at the first step);
* ``mode``, ``events`` (name -> time, NaN until it happens), ``first_ee``,
  ``first_corner``.

The built-in ``contact`` detector is :class:`impact_lfd.modes.ModeTracker`,
the thesis's event rules (4-25..4-28) on the simulator's indentations. A
detector that sees only kinematics (end-effector positions and velocities,
the commanded input) implements the same protocol and is registered in
:data:`impact_lfd.registry.DETECTORS`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

__all__ = ["ImpactDetector"]


@runtime_checkable
class ImpactDetector(Protocol):
    name: str
    mode: tuple[int, int]
    events: dict[str, float]
    first_ee: str | None
    first_corner: str | None

    def reset(self) -> None: ...

    def observe(self, t: float, q, qd, contacts, u=None) -> tuple[int, int]: ...
