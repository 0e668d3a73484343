"""Fitting: the mode-dependent ProMPs of impact-aware LfD (thesis 3-1, 3-2, 4-5) and the
classical baseline (one ProMP over whole, unsegmented, unextended demonstrations)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from impact_lfd.errors import LearningError
from impact_lfd.learning.model import LearnedModel
from impact_lfd.learning.references import ClassicalReference
from impact_lfd.learning.segmentation import (
    CLASSICAL_SIGNALS,
    MODE_SIGNALS,
    MODES,
    _check_logs,
    _check_promp_params,
    _promp_params,
    _where,
    extended_data,
    signal_matrix,
    validate_log,
)
from impact_lfd.log import EVENTS, RolloutLog
from impact_lfd.params import Params, ProMPParams
from impact_lfd.promp import ProMP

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
