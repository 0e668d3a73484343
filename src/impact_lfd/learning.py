"""From demonstrations to mode-dependent extended references (thesis ch. 3, 4-5).

Pipeline (``learn``):

1. **Segmentation** (3-1-1): each demonstration is split by its mode column.
   Mode ``i = 0`` is the samples with mode FREE (end effectors in free motion),
   mode ``i = 1`` the samples with mode LIFT (box lifted). The impact phases
   (IMPACT1, IMPACT2) and DONE are left out. Signals (Appendix C)::

       i = 0:  xi = [x_1, y_1, x_2, y_2, u_1x, u_1y, u_2x, u_2y]                  (C-1)
       i = 1:  xi = [x_b, y_b, theta_b, u_1x, u_1y, u_2x, u_2y, lambda_N1, lambda_N2]  (C-3)

2. **Extension** (3-1 .. 3-6): positions and angles with a first-order hold
   (3-1, 3-2), inputs and forces with a zero-order hold (3-3, 3-4), keeping
   the demonstration's sampling step, backwards to ``t_bw[i]`` and forwards
   to ``t_fw[i]`` with the point counts of (3-5), (3-6).

3. **Mode-dependent ProMPs** (3-2-3): one :class:`~impact_lfd.promp.ProMP` per
   mode, RBF centres spread over ``[t_bw[i], t_fw[i]]`` (3-7 .. 3-10).

:class:`LearnedReference` evaluates ``q_ref``, ``qd_ref``, ``u_ff`` and
``lambda_ref`` of a mode at a time, fast enough for a 1 ms control loop.
:func:`fit_classical` is the classical baseline: one ProMP over whole,
unsegmented, unextended demonstrations.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import DataFileError, LearningError, MissingEventError
from impact_lfd.log import EVENTS, FREE, LIFT, RolloutLog
from impact_lfd.params import Params, ProMPParams
from impact_lfd.promp import LearningWarning, ProMP, fit_weights, rbf_basis, rbf_centres
from impact_lfd.state import NQ, NU, Q_NAMES, U_NAMES

MODEL_KIND = "learned_model"
MODEL_SCHEMA = 1

# --------------------------------------------------------------------------
# signals

HOLDS = {"position": "foh", "angle": "foh", "force": "zoh", "input": "zoh"}
LAMBDA_NAMES: tuple[str, ...] = ("lambda_N1", "lambda_N2")


@dataclass(frozen=True)
class Signal:
    """One learned signal.

    Attributes:
        name: e.g. ``"x_1"``, ``"theta_b"``, ``"u_1x"``, ``"lambda_N1"``.
        kind: ``"position"``, ``"angle"`` (first-order hold) or ``"force"``,
            ``"input"`` (zero-order hold).
        unit: ``"m"``, ``"rad"`` or ``"N"``.
    """

    name: str
    kind: str
    unit: str

    @property
    def hold(self) -> str:
        return HOLDS[self.kind]


def _q_signal(name: str) -> Signal:
    return Signal(name, "angle", "rad") if name.startswith("theta") else Signal(name, "position", "m")


U_SIGNALS = tuple(Signal(n, "input", "N") for n in U_NAMES)
LAMBDA_SIGNALS = tuple(Signal(n, "force", "N") for n in LAMBDA_NAMES)
#: per mode i, the signals of xi (C-1, C-3)
MODE_SIGNALS: dict[int, tuple[Signal, ...]] = {
    0: tuple(_q_signal(n) for n in Q_NAMES[3:7]) + U_SIGNALS,
    1: tuple(_q_signal(n) for n in Q_NAMES[0:3]) + U_SIGNALS + LAMBDA_SIGNALS,
}
#: the classical baseline's signals: all of q, u and the two end-effector normal forces
CLASSICAL_SIGNALS: tuple[Signal, ...] = tuple(_q_signal(n) for n in Q_NAMES) + U_SIGNALS + LAMBDA_SIGNALS
#: (i, k) of the samples learned in mode i
MODE_OF: dict[int, tuple[int, int]] = {0: FREE, 1: LIFT}
#: events opening and closing mode i (None: the start of the demonstration)
MODE_EVENTS: dict[int, tuple[str | None, str]] = {0: (None, "first_ee_contact"),
                                                  1: ("grasp_complete", "first_shelf_contact")}
REQUIRED_EVENTS = ("first_ee_contact", "grasp_complete", "first_shelf_contact")
MODES = (0, 1)


def signal_matrix(log: RolloutLog, signals: Sequence[Signal]) -> np.ndarray:
    """The columns of ``log`` named by ``signals``, shape (N, Q)."""
    cols = []
    for s in signals:
        if s.name in Q_NAMES:
            cols.append(np.asarray(log.q)[:, Q_NAMES.index(s.name)])
        elif s.name in U_NAMES:
            cols.append(np.asarray(log.u)[:, U_NAMES.index(s.name)])
        elif s.name in LAMBDA_NAMES:
            cols.append(np.asarray(log.lambda_N)[:, LAMBDA_NAMES.index(s.name)])
        else:
            raise LearningError(f"unknown signal {s.name!r}")
    return np.stack(cols, axis=1).astype(float)


def _velocity_matrix(log: RolloutLog, signals: Sequence[Signal]) -> np.ndarray:
    """Logged velocities qd of the position/angle signals, (N, n_pos)."""
    return np.stack([np.asarray(log.qd)[:, Q_NAMES.index(s.name)] for s in signals
                     if s.hold == "foh"], axis=1).astype(float)


# --------------------------------------------------------------------------
# validation


def _where(source, d: int | None = None) -> str:
    pre = f"{source}: " if source is not None else ""
    return pre + (f"demonstration {d}: " if d is not None else "")


def _check_promp_params(pp: ProMPParams, source=None) -> None:
    """Re-check the hyper-parameters (ProMPParams validates too; this also
    catches objects built around that validation)."""
    w = _where(source)
    try:
        Zs, tbw, tfw = tuple(pp.Z), tuple(pp.t_bw), tuple(pp.t_fw)
    except TypeError:
        raise LearningError(f"{w}ProMPParams.Z, t_bw, t_fw must be pairs (one value per mode)") from None
    if len(Zs) != 2 or len(tbw) != 2 or len(tfw) != 2:
        raise LearningError(f"{w}ProMPParams.Z, t_bw, t_fw must each hold 2 values (modes 0 and 1)")
    for i in MODES:
        Z = Zs[i]
        if isinstance(Z, bool) or not isinstance(Z, (int, np.integer)) or Z < 1:
            raise LearningError(f"{w}ProMPParams.Z[{i}] = {Z!r} must be an integer >= 1")
        for name, v in (("t_bw", tbw[i]), ("t_fw", tfw[i])):
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise LearningError(f"{w}ProMPParams.{name}[{i}] = {v!r} must be a finite time [s]")
        if not tbw[i] < tfw[i]:
            raise LearningError(f"{w}ProMPParams.t_bw[{i}] = {tbw[i]} must be < t_fw[{i}] = {tfw[i]}")
    h = pp.h
    if not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
        raise LearningError(f"{w}ProMPParams.h = {h!r} must be a finite width > 0 [s^2]")
    lam = pp.lambda_reg
    if not (isinstance(lam, (int, float)) and math.isfinite(lam) and lam >= 0):
        raise LearningError(f"{w}ProMPParams.lambda_reg = {lam!r} must be >= 0")


def _sampling_step(log: RolloutLog, where: str) -> float:
    t = np.asarray(log.t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise LearningError(f"{where}needs at least 2 samples, has {t.size}")
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if not dt > 0 or np.any(steps <= 0):
        raise LearningError(f"{where}times are not strictly increasing")
    if np.max(np.abs(steps - dt)) > 1e-3 * dt:
        raise LearningError(f"{where}sampling is not uniform (steps from {steps.min():.6g} to "
                            f"{steps.max():.6g} s); the extension keeps one sampling step")
    return dt


def validate_log(log: RolloutLog, d: int | None = None, source=None, *,
                 modes: Sequence[int] = MODES) -> float:
    """Check one demonstration for learning; return its sampling step [s].

    Raises:
        LearningError: bad shapes, NaN/Inf, non-uniform time, a mode that is
            not one contiguous block of at least 2 samples, events out of order.
        MissingEventError: a required event is NaN, or a mode has no samples.
    """
    w = _where(source, d)
    try:
        t = np.asarray(log.t, dtype=float)
        arrays = {"q": (np.asarray(log.q, dtype=float), NQ),
                  "qd": (np.asarray(log.qd, dtype=float), NQ),
                  "u": (np.asarray(log.u, dtype=float), NU),
                  "lambda_N": (np.asarray(log.lambda_N, dtype=float), 4)}
        mode = np.asarray(log.mode)
        events = dict(log.events)
    except (AttributeError, TypeError, ValueError) as e:
        raise LearningError(f"{w}not a usable RolloutLog ({e})") from None
    N = t.shape[0] if t.ndim == 1 else -1
    if N < 0:
        raise LearningError(f"{w}t must be 1-D, has shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise LearningError(f"{w}t contains NaN/Inf at sample {int(np.argmin(np.isfinite(t)))}")
    for name, (a, ncol) in arrays.items():
        if a.shape != (N, ncol):
            raise LearningError(f"{w}{name} has shape {a.shape}, expected ({N}, {ncol})")
        used = a[:, :2] if name == "lambda_N" else a
        bad = ~np.isfinite(used)
        if np.any(bad):
            n, c = np.argwhere(bad)[0]
            raise LearningError(f"{w}{name} contains NaN/Inf (first at sample {n}, t = {t[n]:.6g} s, "
                                f"column {c}); the demonstration is unusable")
    if mode.shape != (N, 2):
        raise LearningError(f"{w}mode has shape {mode.shape}, expected ({N}, 2)")
    dt = _sampling_step(log, w)
    for ev in REQUIRED_EVENTS:
        v = events.get(ev, math.nan)
        if v is None or not math.isfinite(float(v)):
            raise MissingEventError(f"{w}event {ev!r} is missing (NaN); a demonstration must grasp the box "
                                    "and reach the shelf to be learned from")
    if not events["first_ee_contact"] <= events["grasp_complete"] <= events["first_shelf_contact"]:
        raise LearningError(f"{w}events out of order: first_ee_contact = {events['first_ee_contact']}, "
                            f"grasp_complete = {events['grasp_complete']}, "
                            f"first_shelf_contact = {events['first_shelf_contact']}")
    for i in modes:
        ik = MODE_OF[i]
        idx = np.flatnonzero((mode[:, 0] == ik[0]) & (mode[:, 1] == ik[1]))
        if idx.size == 0:
            raise MissingEventError(f"{w}no samples in mode {ik} (i = {i}); the demonstration never "
                                    f"{'moved freely' if i == 0 else 'lifted the box'}")
        if idx.size < 2:
            raise LearningError(f"{w}only {idx.size} sample in mode {ik} (i = {i}); need at least 2")
        if idx[-1] - idx[0] + 1 != idx.size:
            raise LearningError(f"{w}the samples of mode {ik} (i = {i}) are not one contiguous block "
                                f"(samples {idx[0]}..{idx[-1]} with gaps)")
    return dt


def _check_logs(logs, source) -> list[float]:
    if logs is None or len(logs) == 0:
        raise LearningError(f"{_where(source)}no demonstrations to learn from (empty set)")
    return [validate_log(lg, d, source) for d, lg in enumerate(logs)]


# --------------------------------------------------------------------------
# segmentation (3-1-1)


@dataclass
class Segment:
    """The original samples of one demonstration in one mode.

    Attributes:
        mode: i (0 or 1).
        demo: index d of the demonstration.
        t: times s_0 .. s_L, shape (L+1,) [s].
        xi: signals, shape (L+1, Q), columns as ``signals``.
        signals: the signals.
        dt: the demonstration's sampling step [s].
    """

    mode: int
    demo: int
    t: np.ndarray
    xi: np.ndarray
    signals: tuple[Signal, ...]
    dt: float


def segment(log: RolloutLog, i: int, *, demo: int = 0, source=None, dt: float | None = None) -> Segment:
    """The samples of mode ``i`` of ``log`` (mode FREE for i = 0, LIFT for i = 1)."""
    if i not in MODES:
        raise LearningError(f"mode i = {i!r}; demonstrations are learned in modes 0 and 1")
    if dt is None:
        dt = validate_log(log, demo, source, modes=(i,))
    mask = log.mode_mask(MODE_OF[i])
    sig = MODE_SIGNALS[i]
    return Segment(i, demo, np.asarray(log.t, dtype=float)[mask], signal_matrix(log, sig)[mask], sig, dt)


# --------------------------------------------------------------------------
# extension (3-1 .. 3-6)

_COUNT_EPS = 1e-9


def extension_counts(s_0: float, s_L: float, dt: float, t_bw: float, t_fw: float) -> tuple[int, int]:
    """E_bw and E_fw of (3-5), (3-6).

    ``t_bw <= s_0 - E_bw dt <= t_bw + dt`` and ``t_fw - dt <= s_L + E_fw dt <= t_fw``
    (up to float round-off of 1e-9 dt).

    Raises:
        LearningError: the data is not inside ``[t_bw, t_fw]`` or dt <= 0.
    """
    if not (dt > 0 and math.isfinite(dt)):
        raise LearningError(f"sampling step dt = {dt!r} must be > 0")
    tol = _COUNT_EPS * dt
    if s_0 < t_bw - tol or s_L > t_fw + tol or s_L < s_0:
        raise LearningError(f"data over [{s_0:.6g}, {s_L:.6g}] s is not inside the extension domain "
                            f"[{t_bw}, {t_fw}] s; move t_bw earlier / t_fw later")
    E_bw = max(0, math.floor((s_0 - t_bw) / dt + _COUNT_EPS))
    E_fw = max(0, math.floor((t_fw - s_L) / dt + _COUNT_EPS))
    return E_bw, E_fw


def extend_foh(x: np.ndarray, E_bw: int, E_fw: int) -> np.ndarray:
    """First-order hold (3-1, 3-2): keep the boundary slope per sample.

    ``x`` has shape (L+1,) or (L+1, Q), L >= 1; returns E_bw + L+1 + E_fw rows.
    """
    x = np.asarray(x, dtype=float)
    if x.shape[0] < 2:
        raise LearningError("a first-order hold needs at least 2 samples")
    k_bw = np.arange(E_bw, 0, -1, dtype=float)      # E_bw .. 1
    k_fw = np.arange(1, E_fw + 1, dtype=float)
    shape = (-1,) + (1,) * (x.ndim - 1)
    bw = x[0] - k_bw.reshape(shape) * (x[1] - x[0])
    fw = x[-1] + k_fw.reshape(shape) * (x[-1] - x[-2])
    return np.concatenate([bw, x, fw], axis=0)


def extend_zoh(x: np.ndarray, E_bw: int, E_fw: int) -> np.ndarray:
    """Zero-order hold (3-3, 3-4): repeat the boundary values."""
    x = np.asarray(x, dtype=float)
    if x.shape[0] < 1:
        raise LearningError("a zero-order hold needs at least 1 sample")
    bw = np.repeat(x[:1], E_bw, axis=0)
    fw = np.repeat(x[-1:], E_fw, axis=0)
    return np.concatenate([bw, x, fw], axis=0)


@dataclass
class Extended:
    """Extended data of one demonstration in one mode (3-7).

    Attributes:
        t: times s_{-E_bw} .. s_{L+E_fw}, shape (n,) [s].
        xi: extended signals, shape (n, Q).
        original: True for the demonstration's own samples, shape (n,).
        E_bw, E_fw: numbers of extended points (3-5, 3-6).
        dt: sampling step [s]; mode, demo, signals as in :class:`Segment`.
    """

    t: np.ndarray
    xi: np.ndarray
    original: np.ndarray
    E_bw: int
    E_fw: int
    dt: float
    mode: int
    demo: int
    signals: tuple[Signal, ...]


def extend(t: np.ndarray, xi: np.ndarray, holds: Sequence[str], dt: float, t_bw: float,
           t_fw: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """Extend samples ``(t, xi)`` to ``[t_bw, t_fw]``.

    Args:
        t: (L+1,) times of the original samples, uniform step dt.
        xi: (L+1, Q) samples.
        holds: per column ``"foh"`` (positions, angles) or ``"zoh"`` (forces, inputs).

    Returns:
        ``(t_ext, xi_ext, original_mask, E_bw, E_fw)``.
    """
    t = np.asarray(t, dtype=float)
    xi = np.asarray(xi, dtype=float)
    if xi.ndim == 1:
        xi = xi[:, None]
    if len(holds) != xi.shape[1]:
        raise LearningError(f"{len(holds)} holds for {xi.shape[1]} signals")
    E_bw, E_fw = extension_counts(float(t[0]), float(t[-1]), dt, t_bw, t_fw)
    t_ext = np.concatenate([t[0] - dt * np.arange(E_bw, 0, -1), t, t[-1] + dt * np.arange(1, E_fw + 1)])
    xi_ext = np.empty((t_ext.size, xi.shape[1]))
    foh = [q for q, hd in enumerate(holds) if hd == "foh"]
    zoh = [q for q, hd in enumerate(holds) if hd == "zoh"]
    if len(foh) + len(zoh) != len(holds):
        raise LearningError(f"holds must be 'foh' or 'zoh', got {list(holds)}")
    if foh:
        xi_ext[:, foh] = extend_foh(xi[:, foh], E_bw, E_fw)
    if zoh:
        xi_ext[:, zoh] = extend_zoh(xi[:, zoh], E_bw, E_fw)
    original = np.zeros(t_ext.size, dtype=bool)
    original[E_bw:E_bw + t.size] = True
    return t_ext, xi_ext, original, E_bw, E_fw


def extend_segment(seg: Segment, t_bw: float, t_fw: float) -> Extended:
    """Extend one :class:`Segment` with each signal's hold."""
    t_ext, xi_ext, orig, E_bw, E_fw = extend(seg.t, seg.xi, [s.hold for s in seg.signals], seg.dt, t_bw, t_fw)
    return Extended(t_ext, xi_ext, orig, E_bw, E_fw, seg.dt, seg.mode, seg.demo, seg.signals)


def extended_data(logs: Sequence[RolloutLog], params: Params | ProMPParams | None = None, *,
                  source=None) -> dict[int, list[Extended]]:
    """Segment and extend every demonstration: ``{i: [Extended per demo]}``."""
    pp = _promp_params(params)
    _check_promp_params(pp, source)
    dts = _check_logs(logs, source)
    out: dict[int, list[Extended]] = {}
    for i in MODES:
        exts = []
        for d, lg in enumerate(logs):
            seg = segment(lg, i, demo=d, source=source, dt=dts[d])
            try:
                exts.append(extend_segment(seg, pp.t_bw[i], pp.t_fw[i]))
            except LearningError as e:
                raise LearningError(f"{_where(source, d)}mode {i}: {e}") from None
        out[i] = exts
    return out


def _promp_params(params) -> ProMPParams:
    if params is None:
        return ProMPParams()
    if isinstance(params, Params):
        return params.promp
    if isinstance(params, ProMPParams):
        return params
    raise LearningError(f"params must be a Params or ProMPParams, got {type(params).__name__}")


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
        if t != self.t:
            self.t = math.nan                      # stays invalid if evaluate raises
            self.ev.evaluate(t)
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

    def _mode(self, i) -> _ModeEval:
        if i == 0:
            return self._ev[0]
        if i == 1:
            return self._ev[1]
        raise LearningError(f"mode i = {i!r}; learned references exist for i = 0 and 1")

    def _get(self, t, i, which: str, table):
        m = self._mode(i)
        idx = table[0] if i == 0 else table[1]
        if type(t) is float or np.ndim(t) == 0:
            m.at(float(t))
            return (m.mean if which == "mean" else m.vel)[idx].copy()
        arr = m.promp.mean(t) if which == "mean" else m.promp.velocity(t)
        return arr[:, idx]

    def q_ref(self, t, i: int) -> np.ndarray:
        return self._get(t, i, "mean", self._q)

    def qd_ref(self, t, i: int) -> np.ndarray:
        return self._get(t, i, "vel", self._q)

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

    def __init__(self, promp: ProMP):
        self.promp = promp
        self._ev = _ModeEval(promp)
        self._q = _idx(promp.names, Q_NAMES)
        self._u = _idx(promp.names, U_NAMES)
        self._lam = _idx(promp.names, LAMBDA_NAMES)

    @property
    def domain(self) -> tuple[float, float]:
        return self.promp.domain

    def _get(self, t, which, idx):
        if type(t) is float or np.ndim(t) == 0:
            self._ev.at(float(t))
            return (self._ev.mean if which == "mean" else self._ev.vel)[idx].copy()
        arr = self.promp.mean(t) if which == "mean" else self.promp.velocity(t)
        return arr[:, idx]

    def q_ref(self, t) -> np.ndarray:
        return self._get(t, "mean", self._q)

    def qd_ref(self, t) -> np.ndarray:
        return self._get(t, "vel", self._q)

    def u_ff(self, t) -> np.ndarray:
        return self._get(t, "mean", self._u)

    def lambda_ref(self, t) -> np.ndarray:
        return self._get(t, "mean", self._lam)

    def sample_reference(self, rng: np.random.Generator) -> ClassicalReference:
        return ClassicalReference(self.promp.with_mean(self.promp.sample_weights(rng, 1)[0]))


# --------------------------------------------------------------------------
# the learned model


@dataclass(eq=False)
class LearnedModel:
    """One ProMP per mode plus what is needed to reproduce and diagnose it.

    Attributes:
        promps: (mode 0, mode 1) ProMPs; ``promps[i].weights`` holds w^d.
        promp_params: the hyper-parameters used.
        params: the full ``Params.to_dict()`` if a Params was given, else None.
        events: (D, 4) event times per demonstration, order of ``log.EVENTS`` [s].
        counts: (D, 2, 2) int, ``counts[d, i] = (E_bw, E_fw)``.
        bounds: (D, 2, 2), ``bounds[d, i] = (s_0, s_L)`` of the original data [s].
        dts: (D,) sampling steps [s].
        provenance: JSON-able origin (source file, seeds, ...).
    """

    promps: tuple[ProMP, ProMP]
    promp_params: ProMPParams
    events: np.ndarray
    counts: np.ndarray
    bounds: np.ndarray
    dts: np.ndarray
    params: dict | None = None
    provenance: dict = field(default_factory=dict)
    #: the classical baseline fit on the same demonstrations (optional, saved with the model)
    classical: ClassicalReference | None = None

    @property
    def D(self) -> int:
        return int(self.events.shape[0])

    def signals(self, i: int) -> tuple[Signal, ...]:
        return MODE_SIGNALS[i]

    def domain(self, i: int) -> tuple[float, float]:
        """The ProMP domain ``[t_bw[i], t_fw[i]]`` of mode i [s]."""
        return self.promps[i].domain

    def expected_domain(self, i: int) -> tuple[float, float]:
        """Where the demonstrations were in mode i: mode 0 ``[min_d s_0, max_d t_0^1|d]``,
        mode 1 ``[min_d t_grasp|d, max_d t_first_shelf|d]`` [s]."""
        ev = {n: self.events[:, k] for k, n in enumerate(EVENTS)}
        if i == 0:
            return float(self.bounds[:, 0, 0].min()), float(ev["first_ee_contact"].max())
        if i == 1:
            return float(ev["grasp_complete"].min()), float(ev["first_shelf_contact"].max())
        raise LearningError(f"mode i = {i!r}; the model has modes 0 and 1")

    def reference(self) -> LearnedReference:
        """The mean references (3-9) of both modes."""
        return LearnedReference(self.promps)

    def sample_reference(self, rng: np.random.Generator) -> LearnedReference:
        """References from one weight draw per mode, w^i ~ N(mu_w^i, Sigma_w^i)."""
        return LearnedReference([p.with_mean(p.sample_weights(rng, 1)[0]) for p in self.promps])

    # -- files ---------------------------------------------------------------

    def save(self, path) -> Path:
        """Write a ``.npz`` (kind ``learned_model``, schema 1) that :meth:`load` reads back exactly."""
        from impact_lfd.io import save_npz

        arrays: dict[str, np.ndarray] = {"events": self.events, "counts": self.counts,
                                         "bounds": self.bounds, "dts": self.dts}
        modes = {}
        for i, p in enumerate(self.promps):
            a, info = p.to_arrays(prefix=f"m{i}_")
            arrays.update(a)
            info["signals"] = [asdict(s) for s in MODE_SIGNALS[i]]
            modes[str(i)] = info
        header = {"params": self.params, "promp_params": asdict(self.promp_params),
                  "provenance": self.provenance, "modes": modes, "event_names": list(EVENTS)}
        if self.classical is not None:
            a, info = self.classical.promp.to_arrays(prefix="classical_")
            arrays.update(a)
            header["classical"] = info
        return save_npz(path, arrays, kind=MODEL_KIND, schema_version=MODEL_SCHEMA, header=header)

    @classmethod
    def load(cls, path) -> LearnedModel:
        from impact_lfd.io import load_npz

        arrays, header = load_npz(path, kind=MODEL_KIND, schema_version=MODEL_SCHEMA)
        try:
            pp_d = header["promp_params"]
            pp = ProMPParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in pp_d.items()})
            promps = tuple(ProMP.from_arrays(arrays, header["modes"][str(i)], prefix=f"m{i}_") for i in MODES)
            classical = (ClassicalReference(ProMP.from_arrays(arrays, header["classical"], prefix="classical_"))
                         if "classical" in header else None)
            return cls(promps, pp, arrays["events"], arrays["counts"], arrays["bounds"], arrays["dts"],
                       header.get("params"), dict(header.get("provenance") or {}), classical)
        except (KeyError, TypeError, ValueError, LearningError) as e:
            raise DataFileError(path, "incomplete or inconsistent learned model "
                                      f"({type(e).__name__}: {e})") from None


def load_model(path) -> LearnedModel:
    return LearnedModel.load(path)


# --------------------------------------------------------------------------
# learning


def learn(logs: Sequence[RolloutLog], params: Params | ProMPParams | None = None, *,
          source=None, provenance: dict | None = None) -> LearnedModel:
    """Segment, extend and fit one ProMP per mode (sections 3-1, 3-2, 4-5).

    Args:
        logs: the D demonstrations.
        params: a :class:`Params` (its ``promp`` is used and the whole is kept
            for the file header) or a :class:`ProMPParams`; default ``Params()``.
        source: file the demonstrations came from; named in error messages.
        provenance: extra JSON-able information stored with the model.

    Raises:
        LearningError: empty set, NaN data, bad hyper-parameters, data outside
            ``[t_bw, t_fw]``, ...
        MissingEventError: a demonstration lacks a required event or mode.
    """
    pp = _promp_params(params)
    _check_promp_params(pp, source)
    dts = _check_logs(logs, source)
    ext = extended_data(logs, pp, source=source)
    D = len(logs)
    promps = []
    for i in MODES:
        names = tuple(s.name for s in MODE_SIGNALS[i])
        where = f"{_where(source)}mode {i}"
        promps.append(ProMP.fit([e.t for e in ext[i]], [e.xi for e in ext[i]], Z=int(pp.Z[i]), h=float(pp.h),
                                t_bw=float(pp.t_bw[i]), t_fw=float(pp.t_fw[i]), names=names,
                                lambda_reg=float(pp.lambda_reg), what=where))
    events = np.array([[float(lg.events.get(e, math.nan)) for e in EVENTS] for lg in logs])
    counts = np.array([[[ext[i][d].E_bw, ext[i][d].E_fw] for i in MODES] for d in range(D)], dtype=np.int64)
    bounds = np.array([[[ext[i][d].t[ext[i][d].original][0], ext[i][d].t[ext[i][d].original][-1]]
                        for i in MODES] for d in range(D)])
    prov = {"n_demos": D, "source": None if source is None else str(source),
            "demo_meta": [dict(lg.meta) for lg in logs]}
    prov.update(provenance or {})
    return LearnedModel((promps[0], promps[1]), pp, events, counts, bounds, np.array(dts, dtype=float),
                        _jsonable(params.to_dict()) if isinstance(params, Params) else None, _jsonable(prov))


def _jsonable(o: Any) -> Any:
    import json

    from impact_lfd.io import _json_default, _nan_to_none

    try:
        return json.loads(json.dumps(_nan_to_none(o), default=_json_default))
    except TypeError:
        return {"unserialisable_provenance": repr(o)}


# --------------------------------------------------------------------------
# classical baseline


def fit_classical(logs: Sequence[RolloutLog], params: Params | ProMPParams | None = None, *,
                  Z: int | None = None, source=None) -> ClassicalReference:
    """Classical ProMP baseline on whole, unsegmented, unextended demonstrations.

    All 7 coordinates of q, the 4 inputs and the 2 end-effector normal forces
    are fit with one set of Z RBFs spread over ``[t_start, t_end]``, where
    ``t_start`` is the latest first sample and ``t_end`` the earliest last
    sample over the demonstrations: demonstrations of different lengths are
    **truncated to the shortest** (no phase variable, no time warping, no
    extension). Impact phases are included as recorded.

    Args:
        Z: number of RBFs; default keeps the centre spacing of mode 1,
            ``round((Z_1 - 1) (t_end - t_start) / (t_fw_1 - t_bw_1)) + 1``.
    """
    pp = _promp_params(params)
    _check_promp_params(pp, source)
    if logs is None or len(logs) == 0:
        raise LearningError(f"{_where(source)}no demonstrations to learn from (empty set)")
    for d, lg in enumerate(logs):
        validate_log(lg, d, source, modes=())
    t0 = max(float(lg.t[0]) for lg in logs)
    t1 = min(float(lg.t[-1]) for lg in logs)
    if not t1 > t0:
        raise LearningError(f"{_where(source)}the demonstrations share no common time span")
    if Z is None:
        Z = int(round((pp.Z[1] - 1) * (t1 - t0) / (pp.t_fw[1] - pp.t_bw[1]))) + 1
    ts, xis = [], []
    tol = 1e-9 * max(1.0, abs(t1))
    for lg in logs:
        t = np.asarray(lg.t, dtype=float)
        keep = (t >= t0 - tol) & (t <= t1 + tol)
        ts.append(np.clip(t[keep], t0, t1))
        xis.append(signal_matrix(lg, CLASSICAL_SIGNALS)[keep])
    promp = ProMP.fit(ts, xis, Z=int(Z), h=float(pp.h), t_bw=t0, t_fw=t1,
                      names=tuple(s.name for s in CLASSICAL_SIGNALS), lambda_reg=float(pp.lambda_reg),
                      what=f"{_where(source)}classical ProMP")
    return ClassicalReference(promp)


# --------------------------------------------------------------------------
# diagnostics


def _match(model: LearnedModel, logs, source) -> list[float]:
    dts = _check_logs(logs, source)
    for i in MODES:
        if model.promps[i].weights is None or model.promps[i].D != len(logs):
            raise LearningError(f"{_where(source)}the model was learned from {model.promps[i].D} "
                                f"demonstrations, {len(logs)} given; diagnose it with the same set")
    return dts


def _velocity_error_rel(promp: ProMP, lo: float, hi: float, dt: float) -> np.ndarray:
    """Per signal, max |analytic velocity - np.gradient(mean)| / range(np.gradient(mean)) on [lo, hi]."""
    step = min(dt / 10.0, math.sqrt(promp.h) / 20.0)
    lo, hi = max(lo, promp.t_bw), min(hi, promp.t_fw)
    n = max(3, int(math.ceil((hi - lo) / step)) + 1)
    grid = np.linspace(lo, hi, n)
    phi, dphi = promp.basis(grid, derivative=True)
    mean = phi @ promp.mean_w
    vel = dphi @ promp.mean_w
    num = np.gradient(mean, grid, axis=0, edge_order=2)
    rng = num.max(axis=0) - num.min(axis=0)
    err = np.abs(vel - num).max(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(rng > 0, err / np.where(rng > 0, rng, 1.0), math.nan)


def boundary_issue(model: LearnedModel, logs: Sequence[RolloutLog], *, mode: int = 0,
                   source=None) -> dict[str, Any]:
    """The boundary issue of section 3-2-1 with and without the extension.

    At the boundary of mode ``mode`` where the impact happens (mode 0: its end,
    the approach to ``first_ee_contact``; mode 1: its start, ``grasp_complete``)
    the analytic velocity of each demonstration's own fit, ``dPsi(s) w^d``, is
    compared with the demonstration's logged velocity qd at its original
    samples ``s`` within one RBF width ``sqrt(h)`` of the boundary, for the
    position/angle signals of that mode. ``err_with`` uses the learned
    (extended) fit, ``err_without`` a fit on the same original samples only,
    its centres spread over the data's own domain ``[s_0, s_L]`` with the same
    centre spacing as the extended fit (so only the extension differs). Errors
    are the max over samples, signals and demonstrations [m/s or rad/s].
    """
    dts = _match(model, logs, source)
    p = model.promps[mode]
    pos = [q for q, s in enumerate(MODE_SIGNALS[mode]) if s.hold == "foh"]
    spacing = (p.t_fw - p.t_bw) / max(1, p.Z - 1)
    width = math.sqrt(p.h)
    err_with = err_without = 0.0
    for d, lg in enumerate(logs):
        seg = segment(lg, mode, demo=d, source=source, dt=dts[d])
        qd = _velocity_matrix(lg, MODE_SIGNALS[mode])[lg.mode_mask(MODE_OF[mode])]
        s0, sL = float(seg.t[0]), float(seg.t[-1])
        near = (seg.t >= sL - width) if mode == 0 else (seg.t <= s0 + width)
        _, dphi = rbf_basis(seg.t[near], p.centres, p.h, derivative=True)
        v_with = dphi @ p.weights[d][:, pos]
        Zn = max(2, int(round((sL - s0) / spacing)) + 1)
        c = rbf_centres(Zn, s0, sL) if sL > s0 else np.array([s0])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LearningWarning)
            Wn = fit_weights(seg.t, seg.xi[:, pos], c, p.h, model.promp_params.lambda_reg)
        _, dphin = rbf_basis(seg.t[near], c, p.h, derivative=True)
        v_without = dphin @ Wn
        err_with = max(err_with, float(np.abs(v_with - qd[near]).max()))
        err_without = max(err_without, float(np.abs(v_without - qd[near]).max()))
    ratio = err_without / err_with if err_with > 0 else (1.0 if err_without == 0 else math.inf)
    return {"mode": mode, "boundary": "end (first_ee_contact)" if mode == 0 else "start (grasp_complete)",
            "window_s": width, "err_with": err_with, "err_without": err_without, "ratio": ratio}


def diagnostics(model: LearnedModel, logs: Sequence[RolloutLog], *, source=None) -> dict[str, Any]:
    """Fit quality per mode and signal, and the boundary-issue ratio.

    Returns::

        {"modes": {"0": {"signals": {"x_1": {"rms_residual": r, "range": R, "unit": "m",
                                             "velocity_error_rel": e}, ...}},
                   "1": {...}},
         "boundary_issue_ratio": b}

    * ``rms_residual``: RMS of ``psi(s) w^d - xi^d`` over the ORIGINAL (not
      extended) samples of all demonstrations, each against its own fit w^d.
    * ``range``: max - min of the signal over those samples.
    * ``velocity_error_rel``: on a grid of step ``min(dt/10, sqrt(h)/20)`` over
      :meth:`LearnedModel.expected_domain`, ``max |dmu/dt (2-15) -
      np.gradient(mu)| / (max - min of np.gradient(mu))`` (NaN, i.e. null in
      JSON, if the mean is constant there).
    * ``boundary_issue_ratio``: ``err_without / err_with`` of
      :func:`boundary_issue` at the end of mode 0 (the approach to the impact).
    """
    dts = _match(model, logs, source)
    out: dict[str, Any] = {"modes": {}}
    for i in MODES:
        p = model.promps[i]
        sq = np.zeros(p.Q)
        n = 0
        lo = np.full(p.Q, np.inf)
        hi = np.full(p.Q, -np.inf)
        for d, lg in enumerate(logs):
            seg = segment(lg, i, demo=d, source=source, dt=dts[d])
            pred = rbf_basis(seg.t, p.centres, p.h) @ p.weights[d]
            sq += ((pred - seg.xi) ** 2).sum(axis=0)
            n += seg.t.size
            lo = np.minimum(lo, seg.xi.min(axis=0))
            hi = np.maximum(hi, seg.xi.max(axis=0))
        rms = np.sqrt(sq / n)
        e_lo, e_hi = model.expected_domain(i)
        verr = _velocity_error_rel(p, e_lo, e_hi, float(np.min(dts)))
        out["modes"][str(i)] = {"signals": {
            s.name: {"rms_residual": float(rms[q]), "range": float(hi[q] - lo[q]), "unit": s.unit,
                     "velocity_error_rel": float(verr[q])}
            for q, s in enumerate(MODE_SIGNALS[i])}}
    out["boundary_issue_ratio"] = float(boundary_issue(model, logs, mode=0, source=source)["ratio"])
    return out


# --------------------------------------------------------------------------
# command


def learn_command(demos_path, out_path) -> dict[str, Any]:
    """Learn from a demonstrations file; write MODEL.npz and MODEL.json (diagnostics).

    The hyper-parameters are those of the file header's ``params`` (else the
    defaults). Prints the RMS residual of each mode and signal; returns the
    diagnostics dict.
    """
    from impact_lfd.errors import ParameterError
    from impact_lfd.io import check_output_file, write_json
    from impact_lfd.log import load_rollouts

    out_path = check_output_file(out_path, suffix=".npz")
    logs, header = load_rollouts(demos_path)
    try:
        params = Params.from_dict(header["params"]) if header.get("params") else Params()
    except (ParameterError, TypeError, AttributeError) as e:
        raise DataFileError(demos_path, f"header 'params' is invalid: {e}") from None
    prov = {"demos": str(demos_path), "demos_header": {k: v for k, v in header.items()
                                                       if k not in ("rollouts", "params")}}
    from impact_lfd.demos import task_statistics

    prov["task"] = task_statistics(logs, params)
    model = learn(logs, params, source=demos_path, provenance=prov)
    model.classical = fit_classical(logs, params, source=demos_path)
    diag = diagnostics(model, logs, source=demos_path)
    print(f"learned from {len(logs)} demonstrations in {demos_path}")
    for i in MODES:
        p = model.promps[i]
        print(f"mode {i}: Z = {p.Z}, domain [{p.t_bw}, {p.t_fw}] s; RMS residual on the original samples:")
        for name, s in diag["modes"][str(i)]["signals"].items():
            print(f"  {name:>10s}  {s['rms_residual']:.3e} {s['unit']:<3s} "
                  f"(range {s['range']:.3g} {s['unit']})")
    print("boundary issue ratio (velocity error without / with extension): "
          f"{diag['boundary_issue_ratio']:.3g}")
    model.save(out_path)
    write_json(out_path.with_suffix(".json"), diag)
    print(f"wrote {out_path} and {out_path.with_suffix('.json')}")
    return diag
