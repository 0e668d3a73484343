"""Diagnostics of a learned model: fit quality per signal and the boundary issue (thesis 3-2-1)."""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from impact_lfd.errors import LearningError
from impact_lfd.learning.model import LearnedModel
from impact_lfd.learning.segmentation import (
    MODE_OF,
    MODE_SIGNALS,
    MODES,
    _check_logs,
    _velocity_matrix,
    _where,
    segment,
)
from impact_lfd.log import RolloutLog
from impact_lfd.promp import LearningWarning, ProMP, fit_weights, rbf_basis, rbf_centres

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


def _unextended_fit(t: np.ndarray, x: np.ndarray, spacing: float, h: float, lambda_reg: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(centres, weights) of an RBF fit (2-8) on the original samples only: centres spread over the
    data's own domain ``[s_0, s_L]`` with the centre spacing ``spacing`` of the extended fit."""
    s0, sL = float(t[0]), float(t[-1])
    Zn = max(2, int(round((sL - s0) / spacing)) + 1)
    c = rbf_centres(Zn, s0, sL) if sL > s0 else np.array([s0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LearningWarning)
        return c, fit_weights(t, x, c, h, lambda_reg)


def boundary_fit(model: LearnedModel, logs: Sequence[RolloutLog], *, mode: int = 0, demo: int = 0,
                 signal: str = "x_1", source=None) -> dict[str, Any]:
    """Thesis fig. 3-6 on real data: one demonstration's own fit of one position signal near the
    boundary of mode ``mode`` where the impact happens, without and with the extension (3-1, 3-2).

    "Without" is the fit of :func:`boundary_issue` on the original samples only (centres over
    ``[s_0, s_L]``, the learned spacing); "with" is the demonstration's own weights ``w^d`` of the
    learned, extended fit. Returns ``t``, ``x``, ``xd`` (the original samples, their logged value and
    velocity), ``grid`` (a fine grid over the data), ``without`` and ``with``, each ``(position,
    velocity)`` on the grid (the velocity analytic, 2-15), ``boundary`` (s_L for mode 0, s_0 for
    mode 1) and ``centres_without``.
    """
    dts = _match(model, logs, source)
    p = model.promps[mode]
    pos = [s.name for s in MODE_SIGNALS[mode] if s.hold == "foh"]
    if signal not in pos:
        from impact_lfd.errors import InputError

        raise InputError(f"signal {signal!r}: fig. 3-6 fits a position of mode {mode}, one of {', '.join(pos)}")
    q, j = p.index(signal), pos.index(signal)
    lg = logs[demo]
    seg = segment(lg, mode, demo=demo, source=source, dt=dts[demo])
    xd = _velocity_matrix(lg, MODE_SIGNALS[mode])[lg.mode_mask(MODE_OF[mode]), j]
    c, Wn = _unextended_fit(seg.t, seg.xi[:, [q]], (p.t_fw - p.t_bw) / max(1, p.Z - 1), p.h,
                            model.promp_params.lambda_reg)
    grid = np.linspace(seg.t[0], seg.t[-1], 20 * seg.t.size)
    phi_n, dphi_n = rbf_basis(grid, c, p.h, derivative=True)
    phi, dphi = rbf_basis(grid, p.centres, p.h, derivative=True)
    w = p.weights[demo][:, q]
    return {"t": seg.t, "x": seg.xi[:, q], "xd": xd, "grid": grid,
            "without": ((phi_n @ Wn)[:, 0], (dphi_n @ Wn)[:, 0]), "with": (phi @ w, dphi @ w),
            "boundary": float(seg.t[-1] if mode == 0 else seg.t[0]), "centres_without": c}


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
        c, Wn = _unextended_fit(seg.t, seg.xi[:, pos], spacing, p.h, model.promp_params.lambda_reg)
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
         "boundary_issue_ratio": b, "ripple": {"0": {"spacing_ms": ..., "signals": {...}}, "1": ...}}

    * ``rms_residual``: RMS of ``psi(s) w^d - xi^d`` over the ORIGINAL (not
      extended) samples of all demonstrations, each against its own fit w^d.
    * ``range``: max - min of the signal over those samples.
    * ``velocity_error_rel``: on a grid of step ``min(dt/10, sqrt(h)/20)`` over
      :meth:`LearnedModel.expected_domain`, ``max |dmu/dt (2-15) -
      np.gradient(mu)| / (max - min of np.gradient(mu))`` (NaN, i.e. null in
      JSON, if the mean is constant there).
    * ``boundary_issue_ratio``: ``err_without / err_with`` of
      :func:`boundary_issue` at the end of mode 0 (the approach to the impact).
    * ``ripple``: :func:`velocity_ripple`.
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
    out["ripple"] = velocity_ripple(model)
    return out


def velocity_ripple(model: LearnedModel, dt: float = 1e-3) -> dict[str, Any]:
    """The ripple of each mode's mean velocity (2-15) at the basis spacing, where RS tracks it.

    On a grid of step ``dt`` over :meth:`LearnedModel.expected_domain`, the ripple of a
    position signal is its mean velocity minus that velocity's moving average over one RBF
    centre spacing (which removes the oscillation of a sum of Gaussians at their spacing
    and keeps the slower motion). Per mode and position signal: ``max_abs`` [unit/s],
    ``percent_of_range`` (of the velocity's max - min there) and the ``spacing_ms`` of the
    centres. A spacing wider than the thesis's (Z over its extension instants) shows here.
    """
    out: dict[str, Any] = {}
    for i in MODES:
        p = model.promps[i]
        lo, hi = model.expected_domain(i)
        t = np.arange(lo, hi + 0.5 * dt, dt)
        spacing = float(np.diff(p.centres).mean()) if p.Z > 1 else float("nan")
        k = max(1, int(round(spacing / dt)))
        vel = p.velocity(t)
        sig = {}
        for q, s in enumerate(MODE_SIGNALS[i]):
            if s.hold != "foh" or t.size <= k:
                continue
            v = vel[:, q]
            smooth = np.convolve(v, np.ones(k) / k, mode="same")
            inner = slice(k, t.size - k)                 # away from the edges of the moving average
            r = np.abs(v - smooth)[inner]
            rng = float(v.max() - v.min())
            mx = float(r.max()) if r.size else float("nan")
            sig[s.name] = {"max_abs": mx, "unit": f"{s.unit}/s",
                           "percent_of_range": float(100 * mx / rng) if rng > 0 else None}
        out[str(i)] = {"spacing_ms": 1e3 * spacing, "signals": sig}
    return out
