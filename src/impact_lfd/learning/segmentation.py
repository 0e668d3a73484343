"""Signals, validation, segmentation and extension of demonstrations (thesis 3-1, Appendix C).

* **Signals** (Appendix C): per mode i the columns of xi, (C-1) for i = 0
  (end-effector positions and inputs) and (C-3) for i = 1 (box pose, inputs
  and end-effector normal forces).
* **Segmentation** (3-1-1): each demonstration is split by its mode column,
  mode ``i = 0`` the samples with mode FREE, ``i = 1`` those with mode LIFT.
* **Extension** (3-1 .. 3-6): positions and angles with a first-order hold
  (3-1, 3-2), inputs and forces with a zero-order hold (3-3, 3-4), keeping
  the demonstration's sampling step, backwards to ``t_bw[i]`` and forwards to
  ``t_fw[i]`` with the point counts of (3-5), (3-6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from impact_lfd.errors import LearningError, MissingEventError
from impact_lfd.log import FREE, LIFT, RolloutLog
from impact_lfd.params import Params, ProMPParams
from impact_lfd.state import NQ, NU, Q_NAMES, U_NAMES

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
    _check_events(events, w)
    _check_mode_blocks(mode, modes, w)
    return dt


def _check_events(events: dict, w: str) -> None:
    """The events that bound the learned modes are present and in order."""
    for ev in REQUIRED_EVENTS:
        v = events.get(ev, math.nan)
        if v is None or not math.isfinite(float(v)):
            raise MissingEventError(f"{w}event {ev!r} is missing (NaN); a demonstration must grasp the box "
                                    "and reach the shelf to be learned from")
    if not events["first_ee_contact"] <= events["grasp_complete"] <= events["first_shelf_contact"]:
        raise LearningError(f"{w}events out of order: first_ee_contact = {events['first_ee_contact']}, "
                            f"grasp_complete = {events['grasp_complete']}, "
                            f"first_shelf_contact = {events['first_shelf_contact']}")


def _check_mode_blocks(mode: np.ndarray, modes: Sequence[int], w: str) -> None:
    """Each learned mode is one contiguous block of at least 2 samples."""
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
