"""Demonstrations: noisy quintic references tracked by the mode-wise QPs (section 4-4).

Demonstration d of seed S draws its references from
``np.random.default_rng(np.random.SeedSequence(S).spawn(n)[d])``, so it is the
same whatever else runs, and the same seed gives the same log bit for bit.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from impact_lfd.log import EVENTS, RolloutLog, save_rollouts
from impact_lfd.params import Params
from impact_lfd.rollout import demo_controller, ee_touching, rollout


def make_plant(name: str, params: Params):
    """A registered plant by name (:data:`impact_lfd.registry.PLANTS`: ``"mujoco"``, ``"ode"``, ...)."""
    from impact_lfd.registry import PLANTS

    return PLANTS.get(name)(params)


def demo_rngs(seed: int, n: int) -> list[np.random.Generator]:
    """One independent generator per demonstration (see module docstring)."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


def run_demo(params: Params, rng: np.random.Generator, plant_name: str = "mujoco", plant=None,
             meta: dict[str, Any] | None = None, detector=None) -> RolloutLog:
    """One demonstration with references drawn from ``rng`` (``detector``: an impact detector object,
    default the ``contact`` detector)."""
    from impact_lfd.references import sample_demo_reference

    ref = sample_demo_reference(params, rng)
    plant = plant or make_plant(plant_name, params)
    ctrl = demo_controller(params, ref)
    log = rollout(plant, ctrl, params, ref.q0, ref.qd0, meta=meta, detector=detector)
    log.meta["reference"] = ref.to_dict()
    lift = ctrl.reference.lift
    log.meta["reference"]["lift"] = None if lift is None else lift.to_dict()
    return log


def generate_demos(n: int, seed: int, params: Params | None = None, plant_name: str = "mujoco",
                   progress: bool = True, on_demo=None, detector: str = "contact") -> list[RolloutLog]:
    """Run ``n`` demonstrations of ``seed``; ``on_demo(d, log)`` is called after each.

    ``detector``: the registered impact detector that drives the mode switches (default ``contact``).
    """
    from tqdm import tqdm

    from impact_lfd.registry import DETECTORS

    params = params or Params()
    logs = []
    plant = make_plant(plant_name, params)
    det = None if detector == "contact" else DETECTORS.get(detector)(params)
    it = tqdm(list(enumerate(demo_rngs(seed, n))), desc=f"demos ({plant_name})", unit="demo",
              disable=not progress, leave=False)
    for d, rng in it:
        log = run_demo(params, rng, plant_name, plant=plant, meta={"seed": seed, "index": d}, detector=det)
        logs.append(log)
        if on_demo:
            on_demo(d, log)
    return logs


def demo_line(d: int, log: RolloutLog) -> str:
    """The one-line summary printed per demonstration."""
    ev = " ".join(f"{k}={v:.3f}" if math.isfinite(v) else f"{k}=--" for k, v in log.events.items())
    status = "ok  " if log.success else "FAIL"
    line = f"demo {d}: {status} {ev} first_ee={log.first_ee} first_corner={log.first_corner}"
    if not log.success:
        line += f" ({log.failure})"
    return line


def save_demos(path, logs: list[RolloutLog], params: Params, seed: int, plant_name: str) -> tuple[Path, Path]:
    """Write the set to ``path`` (.npz) and the summary ``{"demos": [...]}`` beside it (.json)."""
    from impact_lfd.io import write_json

    path = Path(path)
    save_rollouts(path, logs, header={"params": params.to_dict(), "seed": seed, "plant": plant_name})
    js = path.with_suffix(".json")
    write_json(js, {"seed": seed, "plant": plant_name, "demos": [lg.summary() for lg in logs]})
    return path, js


def demo_statistics(logs: list[RolloutLog]) -> dict[str, Any]:
    """Orders and spreads of a demonstration set."""
    ev = {k: [lg.events[k] for lg in logs] for k in EVENTS}
    fc = [lg.events["first_ee_contact"] for lg in logs if math.isfinite(lg.events["first_ee_contact"])]
    return {"n": len(logs), "n_success": int(sum(lg.success for lg in logs)),
            "first_ee": {s: sum(lg.first_ee == s for lg in logs) for s in ("left", "right")},
            "first_corner": {s: sum(lg.first_corner == s for lg in logs) for s in ("left", "right")},
            "first_ee_contact_spread_s": float(max(fc) - min(fc)) if fc else math.nan,
            "events": ev}


def _mean(x) -> float:
    """Mean over the demonstrations that have the value (NaN where none has it)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def ee_contact_times(log: RolloutLog, params: Params) -> list[float]:
    """Per end effector, the first time it touches the box (NaN if never).

    "Touching" is :func:`impact_lfd.rollout.ee_touching`: delta_j > 0 (4-6,
    4-7) while level with its side, the readout the controllers saw.
    """
    on = ee_touching(log, params)
    return [float(log.t[np.argmax(on[:, j])]) if on[:, j].any() else math.nan for j in range(2)]


def task_statistics(logs: list[RolloutLog], params: Params | None = None) -> dict[str, Any]:
    """What executions need from the demonstrations: mean initial state, mean final
    box pose, per-end-effector contact times, the majority corner order, and
    the mean end-effector positions in the box frame at ``grasp_complete``
    (``ee_in_box_grasp_mean``, [^B x_1, ^B y_1, ^B x_2, ^B y_2] [m]: how a run
    that starts grasped, fig. 4-13, places the end effectors on the box).

    ``params`` gives the geometry of the contact readout (default ``Params()``;
    both physics variants share it).
    """
    params = params or Params()
    q0 = np.mean([lg.q[0] for lg in logs], axis=0)
    qf = np.mean([lg.q[-1] for lg in logs], axis=0)
    contact = np.array([ee_contact_times(lg, params) for lg in logs])
    corners = [lg.first_corner for lg in logs if lg.first_corner]
    majority = max(("left", "right"), key=corners.count) if corners else None
    ev = {k: _mean([lg.events[k] for lg in logs]) for k in EVENTS}
    return {"q0_mean": q0.tolist(), "final_box_pose_mean": qf[:3].tolist(),
            "ee_contact_time_mean": [_mean(contact[:, j]) for j in range(2)],
            "first_corner_majority": majority, "events_mean": ev,
            "ee_in_box_grasp_mean": _ee_in_box_at_grasp(logs)}


def _ee_in_box_at_grasp(logs: list[RolloutLog]) -> list[float] | None:
    """Mean over the demonstrations of the end effectors in the box frame at their
    ``grasp_complete`` sample, [^B x_1, ^B y_1, ^B x_2, ^B y_2] [m] (None if none grasped)."""
    from impact_lfd.kinematics import ee_in_box

    rows = [ee_in_box(lg.q[int(np.argmax(lg.t >= lg.events["grasp_complete"]))]).reshape(4)
            for lg in logs if math.isfinite(lg.events["grasp_complete"])]
    return np.mean(rows, axis=0).tolist() if rows else None
