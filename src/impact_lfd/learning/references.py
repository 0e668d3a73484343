"""Fast evaluation of the learned references (thesis 3-9, 3-12, 3-15, 2-15).

:class:`LearnedReference` evaluates ``q_ref``, ``qd_ref``, ``u_ff`` and
``lambda_ref`` of a mode at a time, fast enough for a 1 ms control loop;
:class:`ClassicalReference` is the classical baseline's time-indexed reference.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from impact_lfd.errors import LearningError
from impact_lfd.learning.segmentation import LAMBDA_NAMES
from impact_lfd.promp import ProMP
from impact_lfd.state import Q_NAMES, U_NAMES

# --------------------------------------------------------------------------
# fast references


class _ModeEval:
    """Cached scalar evaluation of one ProMP's mean and velocity."""

    __slots__ = ("promp", "ev", "t", "mean", "vel")

    def __init__(self, promp: ProMP):
        self.promp = promp
        self.ev = promp.evaluator()
        self.t = math.nan
        self.mean = self.ev.mean
        self.vel = self.ev.vel

    def at(self, t: float) -> None:
        """Make ``mean`` and ``vel`` the values at t (read-only arrays, shared with the ProMP's memo)."""
        if t != self.t:
            self.t = math.nan                      # stays invalid if evaluate raises
            self.mean, self.vel = self.ev.evaluate_shared(t)
            self.t = t


def _idx(names: Sequence[str], wanted: Sequence[str]):
    ix = [list(names).index(n) for n in wanted]
    if ix == list(range(ix[0], ix[0] + len(ix))):
        return slice(ix[0], ix[0] + len(ix))
    return np.array(ix)


class LearnedReference:
    """Mode-dependent extended references (3-12, 3-15) from the ProMP means.

    ``q_ref(t, i)``: mode 0 the end-effector coordinates ``[x_1, y_1, x_2, y_2]``
    [m], mode 1 the box ``[x_b, y_b, theta_b]`` [m, rad]; ``qd_ref(t, i)`` their
    analytic derivative (2-15); ``u_ff(t, i)`` the feedforward
    ``[u_1x, u_1y, u_2x, u_2y]`` [N]; ``lambda_ref(t, 1)`` ``[lambda_N1,
    lambda_N2]`` [N]. Each accepts a scalar t (fast path: the basis is
    evaluated once per (t, i) and shared by the four calls) or an array of
    times (rows per time), and raises :class:`~impact_lfd.errors.DomainError`
    outside ``[t_bw[i], t_fw[i]]``. Returned arrays are fresh copies.
    """

    #: q_ref, qd_ref, u_ff, lambda_ref also take arrays of times
    vectorized = True

    def __init__(self, promps: Sequence[ProMP]):
        if len(promps) != 2:
            raise LearningError("a LearnedReference needs one ProMP per mode (2)")
        self.promps = tuple(promps)
        self._ev = (_ModeEval(promps[0]), _ModeEval(promps[1]))
        n0, n1 = promps[0].names, promps[1].names
        self._q = (_idx(n0, Q_NAMES[3:7]), _idx(n1, Q_NAMES[0:3]))
        self._u = (_idx(n0, U_NAMES), _idx(n1, U_NAMES))
        self._lam = _idx(n1, LAMBDA_NAMES)

    def domain(self, i: int) -> tuple[float, float]:
        """``(t_bw[i], t_fw[i])`` [s]."""
        return self._mode(i).promp.domain

    def set_clock(self, clock) -> None:
        """The sample times the scalar evaluations will come at (a plant's ``sample_times``), or None: see
        :class:`~impact_lfd.promp.ScalarEvaluator`."""
        for m in self._ev:
            m.ev.set_clock(clock)

    def _mode(self, i) -> _ModeEval:
        if i == 0:
            return self._ev[0]
        if i == 1:
            return self._ev[1]
        raise LearningError(f"mode i = {i!r}; learned references exist for i = 0 and 1")

    def _get(self, t, i, which: str, table):
        if i == 0:
            m, idx = self._ev[0], table[0]
        elif i == 1:
            m, idx = self._ev[1], table[1]
        else:
            m = self._mode(i)                       # raises
        if type(t) is float or np.ndim(t) == 0:
            m.at(float(t))
            return (m.mean if which == "mean" else m.vel)[idx].copy()
        arr = m.promp.mean(t) if which == "mean" else m.promp.velocity(t)
        return arr[:, idx]

    def ref_pair(self, t: float, i: int) -> tuple[np.ndarray, np.ndarray]:
        """``(q_ref(t, i), qd_ref(t, i))`` at a scalar t, as read-only views (no copies; the control loop's
        path): valid until the ProMP's memo is cleared, the same values as the copies."""
        if i == 0:
            m, idx = self._ev[0], self._q[0]
        elif i == 1:
            m, idx = self._ev[1], self._q[1]
        else:
            self._mode(i)                           # raises
        m.at(float(t))
        return m.mean[idx], m.vel[idx]

    def q_ref(self, t, i: int) -> np.ndarray:
        return self._get(t, i, "mean", self._q)

    def qd_ref(self, t, i: int) -> np.ndarray:
        return self._get(t, i, "vel", self._q)

    def qdd_ref(self, t, i: int) -> np.ndarray:
        """The analytic second derivative of q_ref(t, i) (beyond the thesis, whose 4-30 uses 0)."""
        idx = self._q[0] if i == 0 else self._q[1]
        return self._mode(i).promp.acceleration(t)[..., idx]

    def u_ff(self, t, i: int) -> np.ndarray:
        return self._get(t, i, "mean", self._u)

    def lambda_ref(self, t, i: int = 1) -> np.ndarray:
        if i != 1:
            self._mode(i)
            raise LearningError(f"mode i = {i}: only mode 1 (box lifted) has a normal-force reference")
        return self._get(t, 1, "mean", (None, self._lam))


class ClassicalReference:
    """The classical baseline: one ProMP over whole demonstrations, indexed by time only.

    ``q_ref(t)`` (7,) all of q, ``qd_ref(t)`` (7,), ``u_ff(t)`` (4,),
    ``lambda_ref(t)`` (2,) end-effector normal forces; domain ``[t_start, t_end]``.
    """

    #: q_ref, qd_ref, u_ff, lambda_ref also take arrays of times
    vectorized = True

    def __init__(self, promp: ProMP):
        self.promp = promp
        self._ev = _ModeEval(promp)
        self._q = _idx(promp.names, Q_NAMES)
        self._u = _idx(promp.names, U_NAMES)
        self._lam = _idx(promp.names, LAMBDA_NAMES)

    @property
    def domain(self) -> tuple[float, float]:
        return self.promp.domain

    def set_clock(self, clock) -> None:
        """As :meth:`LearnedReference.set_clock`."""
        self._ev.ev.set_clock(clock)

    def _get(self, t, which, idx):
        if type(t) is float or np.ndim(t) == 0:
            self._ev.at(float(t))
            return (self._ev.mean if which == "mean" else self._ev.vel)[idx].copy()
        arr = self.promp.mean(t) if which == "mean" else self.promp.velocity(t)
        return arr[:, idx]

    def ref_pair(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q_ref(t), qd_ref(t))`` at a scalar t, as read-only arrays (views where the signals are in
        order; the control loop's path): the same values as the copies."""
        self._ev.at(float(t))
        return self._ev.mean[self._q], self._ev.vel[self._q]

    def q_ref(self, t) -> np.ndarray:
        return self._get(t, "mean", self._q)

    def qd_ref(self, t) -> np.ndarray:
        return self._get(t, "vel", self._q)

    def qdd_ref(self, t) -> np.ndarray:
        """The analytic second derivative of q_ref(t) (7,)."""
        return self.promp.acceleration(t)[..., self._q]

    def u_ff(self, t) -> np.ndarray:
        return self._get(t, "mean", self._u)

    def lambda_ref(self, t) -> np.ndarray:
        return self._get(t, "mean", self._lam)

    def sample_reference(self, rng: np.random.Generator) -> ClassicalReference:
        return ClassicalReference(self.promp.with_mean(self.promp.sample_weights(rng, 1)[0]))
