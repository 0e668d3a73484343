"""Demonstrations as long-format CSV: ``impact-lfd export-demos`` and ``import-demos``.

One row per sample, one file for a whole set::

    demo,t,x_b,y_b,theta_b,x_1,y_1,x_2,y_2,u_1x,u_1y,u_2x,u_2y[,lambda_N1,lambda_N2][,x_b_dot,...,y_2_dot]

Units and frames (the thesis's, Table 4-2): positions in metres in the world
frame A (x to the right, y up; MuJoCo's z), theta_b in radians counter-clockwise,
time in seconds, inputs u in newtons (the force on each end effector, world
frame), ``lambda_N1``, ``lambda_N2`` the normal forces of the end effectors on the
box [N] (eq. 4-3). ``demo`` numbers the demonstrations (integers, any order of
first appearance); within one, t increases by the control period
``params.sim.dt``. The velocity columns ``<name>_dot`` [m/s, rad/s] are optional:
when absent, the importer differentiates q (second-order central differences,
one-sided at the ends; ``numpy.gradient``). Export always writes them, with 17
significant digits, so a round trip is exact.

Import computes the indentations (4-6, 4-7, 4-9, 4-10) from q and the model
geometry and the modes and events with the chosen detector (the contact
detector's rules 4-25..4-28 on those indentations by default). A demonstration
without both impact phases is refused, as are missing columns, NaN, a
non-monotonic time and a sampling rate other than the control period's; each
message names the line and the column.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.errors import InputError
from impact_lfd.log import EVENTS, RolloutLog
from impact_lfd.params import Params
from impact_lfd.state import Q_NAMES, U_NAMES

__all__ = ["COLUMNS", "FORCE_COLUMNS", "VELOCITY_COLUMNS", "export_csv", "import_csv", "logs_from_rows"]

#: the required columns, in order
COLUMNS = ("demo", "t", *Q_NAMES, *U_NAMES)
#: optional: the end effectors' normal forces on the box
FORCE_COLUMNS = ("lambda_N1", "lambda_N2")
#: optional: the generalized velocities
VELOCITY_COLUMNS = tuple(f"{n}_dot" for n in Q_NAMES)


def export_csv(logs, path: str | os.PathLike) -> Path:
    """Write demonstration logs to ``path`` in the format above (atomically)."""
    path = Path(path)
    header = [*COLUMNS, *FORCE_COLUMNS, *VELOCITY_COLUMNS]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for d, lg in enumerate(logs):
            block = np.column_stack([lg.t, lg.q, lg.u, lg.lambda_N[:, :2], lg.qd])
            for row in block.tolist():
                w.writerow([d, *(repr(x) for x in row)])
    os.replace(tmp, path)
    return path


def _read(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        with open(path, newline="") as f:
            rows = [(i + 1, r) for i, r in enumerate(csv.reader(f)) if r and not r[0].startswith("#")]
    except (UnicodeDecodeError, csv.Error) as e:
        raise InputError(f"{path}: not a readable CSV file ({e})") from None
    if not rows:
        raise InputError(f"{path}: empty file; the first line must name the columns: {', '.join(COLUMNS)}")
    return [c.strip() for c in rows[0][1]], rows[1:]


def import_csv(path: str | os.PathLike, params: Params | None = None, detector: str = "contact"
               ) -> list[RolloutLog]:
    """The demonstrations in the CSV ``path``, as logs with modes and events (see the module docstring)."""
    path = Path(path)
    params = params or Params()
    header, rows = _read(path)
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path} line 1: missing column(s) {', '.join(missing)}; the columns are "
                         f"{', '.join(COLUMNS)} (and optionally {', '.join(FORCE_COLUMNS)} and the velocities "
                         f"<name>_dot)")
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise InputError(f"{path} line 1: column(s) {', '.join(dup)} appear twice")
    return logs_from_rows(path, header, rows, params, detector)


def _number(path: Path, line: int, col: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise InputError(f"{path} line {line}, column {col}: {text!r} is not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{path} line {line}, column {col}: {text!r}; every value must be a finite number")
    return v


def logs_from_rows(path: Path, header: list[str], rows, params: Params, detector: str) -> list[RolloutLog]:
    """Parse and check the data rows (line numbers as in the file), then detect each demonstration's modes."""
    idx = {c: header.index(c) for c in header}
    wanted = [c for c in (*COLUMNS, *FORCE_COLUMNS, *VELOCITY_COLUMNS) if c in idx]
    has_f = all(c in idx for c in FORCE_COLUMNS)
    has_v = all(c in idx for c in VELOCITY_COLUMNS)
    demos: dict[int, list[tuple[int, list[float]]]] = {}
    for line, r in rows:
        if len(r) != len(header):
            raise InputError(f"{path} line {line}: {len(r)} values for {len(header)} columns")
        vals = [_number(path, line, c, r[idx[c]]) for c in wanted]
        d = vals[0]
        if d != int(d) or d < 0:
            raise InputError(f"{path} line {line}, column demo: {r[idx['demo']]!r}; demonstrations are numbered "
                             "with non-negative integers")
        demos.setdefault(int(d), []).append((line, vals[1:]))
    if not demos:
        raise InputError(f"{path}: no data rows below the header")
    cols = wanted[1:]
    out = []
    for d, block in demos.items():
        lines = [ln for ln, _ in block]
        data = np.array([v for _, v in block])
        col = {c: data[:, j] for j, c in enumerate(cols)}
        _check_time(path, d, lines, col["t"], params.sim.dt)
        q = np.column_stack([col[n] for n in Q_NAMES])
        qd = (np.column_stack([col[f"{n}_dot"] for n in Q_NAMES]) if has_v
              else np.gradient(q, col["t"], axis=0, edge_order=2))
        u = np.column_stack([col[n] for n in U_NAMES])
        lam = np.zeros((len(lines), 4))
        if has_f:
            lam[:, 0], lam[:, 1] = col["lambda_N1"], col["lambda_N2"]
        out.append(_detect(path, d, lines, col["t"], q, qd, u, lam, params, detector))
    return out


def _check_time(path: Path, d: int, lines: list[int], t: np.ndarray, dt: float) -> None:
    if t.size < 3:
        raise InputError(f"{path} demo {d}: {t.size} samples; a demonstration needs its whole task")
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InputError(f"{path} line {lines[k]}, column t: time {float(t[k])!r} does not increase (previous "
                         f"{float(t[k - 1])!r}); sort each demonstration by time")
    off = np.flatnonzero(np.abs(step - dt) > 1e-6 * dt + 1e-12)
    if off.size:
        k = int(off[0]) + 1
        raise InputError(f"{path} line {lines[k]}, column t: step {step[k - 1]:.6g} s; the samples must be "
                         f"the control period apart, sim.dt = {dt:g} s (resample, or --set sim.dt=...)")


def _detect(path: Path, d: int, lines, t, q, qd, u, lam, params: Params, detector: str) -> RolloutLog:
    """A log of one imported demonstration: indentations from q, modes and events from the detector."""
    from impact_lfd.kinematics import contact_geometry
    from impact_lfd.registry import DETECTORS
    from impact_lfd.state import Contacts

    det = DETECTORS.get(detector)(params)
    det.reset()
    n = t.size
    delta = np.zeros((n, 4))
    mode = np.zeros((n, 2), dtype=np.int64)
    prev_u = None
    for k in range(n):
        dl, dd, on3, on4, al1, al2 = contact_geometry(q[k].tolist(), qd[k].tolist(), params.model)
        delta[k] = dl
        c = Contacts(delta=np.array(dl), delta_dot=np.array(dd), lambda_N=lam[k].copy(), lambda_T=np.zeros(4),
                     on_shelf=np.array([False, False, on3, on4]), ee_alongside=np.array([al1, al2]))
        mode[k] = det.observe(float(t[k]), q[k], qd[k], c, prev_u)
        prev_u = u[k]
    missing = [e for e in EVENTS if not math.isfinite(det.events[e])]
    if missing:
        raise InputError(f"{path} demo {d} (lines {lines[0]}-{lines[-1]}): the {detector} detector finds no "
                         f"{', '.join(missing)}; a demonstration must hold both impact phases (the grasp and "
                         "the placement on the shelf)")
    log = RolloutLog(t=np.asarray(t, float), q=q, qd=qd, u=u, lambda_N=lam, lambda_T=np.zeros((n, 4)), delta=delta,
                     mode=mode, events=dict(det.events), first_ee=det.first_ee, first_corner=det.first_corner,
                     success=True, failure=None,
                     meta={"imported": str(path), "demo": d, "detector": detector,
                           "success": "all four events found in the imported data"})
    return log


def summary(logs) -> dict[str, Any]:
    return {"demos": len(logs), "samples": int(sum(len(lg) for lg in logs))}
