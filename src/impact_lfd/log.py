"""The rollout log: one dataclass for demonstrations and executions alike.

Sample n holds the state at ``t[n]``, the contact readout at ``t[n]`` and the
input ``u[n]`` applied over ``[t[n], t[n] + dt)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# thesis event names (section 4-3-5); values are times [s], NaN when missing
EVENTS: tuple[str, ...] = ("first_ee_contact", "grasp_complete", "first_shelf_contact", "placed")
# (i, k) of each mode; DONE follows the second impact phase
FREE, IMPACT1, LIFT, IMPACT2, DONE = (0, 0), (0, 1), (1, 0), (1, 1), (2, 0)
MODES: tuple[tuple[int, int], ...] = (FREE, IMPACT1, LIFT, IMPACT2, DONE)


@dataclass
class RolloutLog:
    """One rollout (a demonstration or an execution).

    Attributes:
        t: times, shape (N,) [s].
        q, qd: state, shape (N, 7), order of :data:`impact_lfd.state.Q_NAMES`.
        u: input applied from t[n], shape (N, 4) [N].
        lambda_N, lambda_T: contact forces, shape (N, 4) [N] (see
            :class:`impact_lfd.state.Contacts` for the conventions).
        delta: indentations delta_1..delta_4, shape (N, 4) [m].
        mode: hybrid mode (i, k) at t[n], shape (N, 2) int.
        events: event name -> time [s] (NaN when it did not happen).
        first_ee: "left" (end effector 1) or "right" (2), or None.
        first_corner: "left" (p_3) or "right" (p_4), or None.
        success: whether the rollout met the success definition.
        failure: None, or why it failed.
        meta: free-form JSON-able information (seed, plant, controller, ...).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    u: np.ndarray
    lambda_N: np.ndarray
    lambda_T: np.ndarray
    delta: np.ndarray
    mode: np.ndarray
    events: dict[str, float] = field(default_factory=lambda: {e: math.nan for e in EVENTS})
    first_ee: str | None = None
    first_corner: str | None = None
    success: bool = False
    failure: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    ARRAYS = ("t", "q", "qd", "u", "lambda_N", "lambda_T", "delta", "mode")

    def __len__(self) -> int:
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0]) if len(self) > 1 else math.nan

    def columns(self) -> dict[str, np.ndarray]:
        """The log as named columns: ``t``, q (``x_b`` ... ``y_2``), u (``u_1x`` ... ``u_2y``), the contact
        forces ``lambda_N1..4``, ``lambda_T1..4`` and indentations ``delta_1..4`` (contacts 1, 2: the end
        effectors; 3, 4: the box's bottom-left and bottom-right corners), and ``mode_i``, ``mode_k``."""
        from impact_lfd.state import Q_NAMES, U_NAMES

        cols: dict[str, np.ndarray] = {"t": self.t}
        cols.update({n: self.q[:, j] for j, n in enumerate(Q_NAMES)})
        cols.update({f"{n}_dot": self.qd[:, j] for j, n in enumerate(Q_NAMES)})
        cols.update({n: self.u[:, j] for j, n in enumerate(U_NAMES)})
        for name, arr in (("lambda_N", self.lambda_N), ("lambda_T", self.lambda_T), ("delta_", self.delta)):
            cols.update({f"{name}{z + 1}": arr[:, z] for z in range(arr.shape[1])})
        cols["mode_i"], cols["mode_k"] = self.mode[:, 0], self.mode[:, 1]
        return cols

    def to_dataframe(self):
        """A ``pandas.DataFrame`` of :meth:`columns` (pandas is an optional dependency: ``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError:
            from impact_lfd.errors import InputError

            raise InputError("RolloutLog.to_dataframe needs pandas: pip install pandas "
                             "(or use RolloutLog.columns(), a dict of numpy arrays)") from None
        return pd.DataFrame(self.columns())

    def mode_mask(self, mode: tuple[int, int]) -> np.ndarray:
        """Boolean mask of the samples in ``mode`` (i, k), shape (N,)."""
        return (self.mode[:, 0] == mode[0]) & (self.mode[:, 1] == mode[1])

    def summary(self) -> dict[str, Any]:
        """The JSON-able per-rollout summary (success, failure, events, orders)."""
        return {"success": bool(self.success), "failure": self.failure,
                "events": {k: (None if not math.isfinite(v) else float(v)) for k, v in self.events.items()},
                "first_ee": self.first_ee, "first_corner": self.first_corner}

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        return {prefix + k: np.asarray(getattr(self, k)) for k in self.ARRAYS}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], info: dict[str, Any], prefix: str = "") -> RolloutLog:
        kw = {k: np.asarray(arrays[prefix + k]) for k in cls.ARRAYS}
        ev = {k: (math.nan if info["events"].get(k) is None else float(info["events"][k])) for k in EVENTS}
        return cls(**kw, events=ev, first_ee=info.get("first_ee"), first_corner=info.get("first_corner"),
                   success=bool(info.get("success", False)), failure=info.get("failure"),
                   meta=dict(info.get("meta", {})))

    def info(self) -> dict[str, Any]:
        d = self.summary()
        d["meta"] = self.meta
        return d


# --------------------------------------------------------------------------
# sets of rollouts on disk (demonstrations)

DEMOS_KIND = "demonstrations"
DEMOS_SCHEMA = 1


def save_rollouts(path, logs: list[RolloutLog], *, kind: str = DEMOS_KIND, schema_version: int = DEMOS_SCHEMA,
                  header: dict[str, Any] | None = None):
    """Save rollouts to one ``.npz``: arrays ``d{n}_{name}``, per-rollout info in the header.

    ``header`` typically holds ``params`` (``Params.to_dict()``) and ``seed``.
    """
    from impact_lfd.io import save_npz

    arrays: dict[str, np.ndarray] = {}
    for n, lg in enumerate(logs):
        arrays.update(lg.to_arrays(prefix=f"d{n}_"))
    h = dict(header or {})
    h["rollouts"] = [lg.info() for lg in logs]
    return save_npz(path, arrays, kind=kind, schema_version=schema_version, header=h)


def load_rollouts(path, *, kind: str = DEMOS_KIND, schema_version: int = DEMOS_SCHEMA
                  ) -> tuple[list[RolloutLog], dict[str, Any]]:
    """Load what :func:`save_rollouts` wrote; returns (logs, header)."""
    from impact_lfd.errors import DataFileError
    from impact_lfd.io import load_npz

    arrays, header = load_npz(path, kind=kind, schema_version=schema_version)
    infos = header.get("rollouts")
    if not isinstance(infos, list):
        raise DataFileError(path, "header has no 'rollouts' list")
    logs = []
    for n, info in enumerate(infos):
        try:
            lg = RolloutLog.from_arrays(arrays, info, prefix=f"d{n}_")
        except KeyError as e:
            raise DataFileError(path, f"rollout {n} is missing array {e}") from None
        except (TypeError, ValueError, AttributeError) as e:
            raise DataFileError(path, f"rollout {n} has a malformed record ({type(e).__name__}: {e})") from None
        bad = _shape_problem(lg)
        if bad:
            raise DataFileError(path, f"rollout {n}: {bad}")
        logs.append(lg)
    return logs, header


#: the columns of each logged array (rows: samples)
_COLS = {"q": 7, "qd": 7, "u": 4, "lambda_N": 4, "lambda_T": 4, "delta": 4, "mode": 2}


def _shape_problem(lg: RolloutLog) -> str | None:
    """What is wrong with the shapes of a loaded log, or None."""
    if lg.t.ndim != 1:
        return f"t has shape {lg.t.shape}, expected (N,)"
    n = lg.t.shape[0]
    for name, k in _COLS.items():
        a = getattr(lg, name)
        if a.shape != (n, k):
            return f"{name} has shape {a.shape}, expected ({n}, {k})"
    return None
