"""``impact-lfd ablate --task dual_panda``: what each chosen contact and control setting of this task costs.

The settings of :mod:`impact_lfd.dual_panda.params` that are chosen here rather than taken from a source
(the Panda datasheet, the thesis), each over a grid with the others at their defaults:

* ``cone_impratio`` -- MuJoCo's friction cone and impratio (``ContactParams.cone``, ``.impratio``):
  elliptic with impratio 100 (the default; with pyramidal and impratio 1 the held box creeps);
* ``squeeze`` -- the impact-phase feedforward along the plate normals (``PandaControllerParams.squeeze``,
  with 15 N the box rebounds);
* ``torque_rate`` -- the |d tau / dt| limit (``torque_rate`` and ``torque_rate_on``): ``off``, or a limit in
  N m/s (1000, the Panda's 1 N m per ms, is the default);
* ``friction_timeconst`` -- the time constant of the contacts' frictional dimensions
  (``ContactParams.solreffriction``, default 3 ms; 0.01 s was the prototype's, its solref). A held box creeps
  along the plates at a rate that grows with it (MuJoCo's friction rows have no position term);
* ``normal_timeconst`` -- the time constant of the contacts' normal dimension (``ContactParams.solref``,
  default 20 ms; the prototype's 10 ms): with the stiffer one, a plate that meets the face slightly tilted
  touches at one corner, about which the held box turns;
* ``moment_cost`` -- the lifting QP's cost on the plates' moments (``PandaControllerParams.w_moment``):
  without it the moments sit at the wrench cone's limits.

Each job (departure, value, seed) makes that seed's demonstrations (the ``demos --task dual_panda`` noise),
learns the model and runs RS in every scenario of :data:`impact_lfd.dual_panda.scenarios.SCENARIOS`; the
rows, the resume and ``ablation.json`` are the planar ablation's (:func:`impact_lfd.ablation.ablate`), with
the per-RS-run numbers ``first_impact_phase_s`` (first plate contact to ``grasp_complete``),
``peak_torque_rate_Nm_per_ms`` and ``slip_mm`` (the plates' contact points' drift while held).
"""

from __future__ import annotations

from typing import Any

from impact_lfd.ablation import AblationTask, Departure
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.errors import ImpactLfdError

__all__ = ["DEPARTURES", "ABLATION_TASK"]


def _cone(p: DualPandaParams, label: str) -> DualPandaParams:
    cone, impratio = label.split(",")
    return p.replace(contact=p.contact.replace(cone=cone, impratio=float(impratio)))


def _cone_label(p: DualPandaParams) -> str:
    return f"{p.contact.cone},{p.contact.impratio:g}"


def _squeeze(p: DualPandaParams, v) -> DualPandaParams:
    return p.replace(controller=p.controller.replace(squeeze=float(v)))


def _torque_rate(p: DualPandaParams, v) -> DualPandaParams:
    if v == "off":
        return p.replace(controller=p.controller.replace(torque_rate_on=False))
    return p.replace(controller=p.controller.replace(torque_rate_on=True, torque_rate=float(v)))


def _torque_rate_label(p: DualPandaParams):
    return p.controller.torque_rate if p.controller.torque_rate_on else "off"


def _normal_timeconst(p: DualPandaParams, v) -> DualPandaParams:
    return p.replace(contact=p.contact.replace(solref=(float(v), p.contact.solref[1])))


def _moment_cost(p: DualPandaParams, v) -> DualPandaParams:
    return p.replace(controller=p.controller.replace(w_moment=float(v)))


def _friction_timeconst(p: DualPandaParams, v) -> DualPandaParams:
    return p.replace(contact=p.contact.replace(solreffriction=(float(v), p.contact.solref[1])))


def _friction_timeconst_label(p: DualPandaParams) -> float:
    """The time constant of the contacts' frictional dimensions: ``solreffriction``'s, or solref's when
    ``solreffriction`` is MuJoCo's (0, 0)."""
    srf = p.contact.solreffriction
    return float(srf[0]) if any(srf) else float(p.contact.solref[0])


DEPARTURES: dict[str, Departure] = {d.name: d for d in (
    Departure("cone_impratio", "cone,impratio", ("pyramidal,1", "elliptic,1", "elliptic,100"), _cone, _cone_label,
              doc="MuJoCo's friction cone and impratio of every contact"),
    Departure("squeeze", "N", (15.0, 30.0, 45.0), _squeeze, lambda p: p.controller.squeeze,
              doc="impact-phase feedforward along the plate normals"),
    Departure("torque_rate", "N m/s", ("off", 500.0, 1000.0), _torque_rate, _torque_rate_label,
              doc="limit on |d tau / dt| (off: none)"),
    Departure("friction_timeconst", "s", (0.01, 0.005, 0.003, 0.002), _friction_timeconst,
              _friction_timeconst_label,
              doc="time constant of the contacts' frictional dimensions (solreffriction)"),
    Departure("normal_timeconst", "s", (0.01, 0.015, 0.02), _normal_timeconst, lambda p: p.contact.solref[0],
              doc="time constant of the contacts' normal dimension (solref; 0.01: the prototype's)"),
    Departure("moment_cost", "", (0.0, 1e-3), _moment_cost, lambda p: p.controller.w_moment,
              doc="lifting QP's cost on the plates' moments (controller.w_moment; 0: none)"),
)}

#: the per-RS-run numbers of ``ablation.json``
METRICS = ("first_impact_phase_s", "peak_torque_rate_Nm_per_ms", "slip_mm")


def _job(name: str, value, seed: int, params_dict: dict, scenarios) -> dict[str, Any]:
    """Worker: the demonstrations, the learning and RS in every scenario for one (departure, value, seed)."""
    import math

    import numpy as np

    from impact_lfd.dual_panda.commands import params_from_dict
    from impact_lfd.dual_panda.learning import learn, noisy_params, run_scenario
    from impact_lfd.dual_panda.scripted import run_scripted

    params = DEPARTURES[name].apply(params_from_dict(params_dict), value)
    row: dict[str, Any] = {"departure": name, "value": value, "seed": seed, "demo_success": [], "rs": {}}
    rng = np.random.default_rng(seed)             # the noise of `demos --task dual_panda --seed SEED`
    try:
        runs = [run_scripted(noisy_params(params, rng)) for _ in range(params.learn.n_demos)]
        row["demo_success"] = [bool(r.success) for r in runs]
        bad = [k for k, r in enumerate(runs) if not r.success]
        if bad:
            row["error"] = f"LearningError: demonstration(s) {bad} failed ({runs[bad[0]].reason})"
            return row
        learned = learn(runs, params)
    except ImpactLfdError as e:
        row["error"] = f"{type(e).__name__}: {e}"
        return row
    for sc in scenarios:
        try:
            r = run_scenario(params, learned, sc, "rs")
        except ImpactLfdError as e:
            row["rs"][sc] = {"success": False, "failure": f"{type(e).__name__}: {e}"}
            continue
        m = r.metrics
        ph = m.get("impact_phase_ms")
        row["rs"][sc] = {"success": bool(r.success), "failure": r.reason,
                         "first_impact_phase_s": None if ph is None or not math.isfinite(ph) else 1e-3 * ph,
                         "peak_torque_rate_Nm_per_ms": m.get("peak_torque_rate_Nm_per_ms"),
                         "slip_mm": m.get("slip_mm")}
    return row


def _params_to_dict(p: DualPandaParams) -> dict:
    from impact_lfd.dual_panda.commands import params_to_dict

    return params_to_dict(p)


def _scenarios() -> list[str]:
    from impact_lfd.dual_panda.scenarios import SCENARIOS

    return list(SCENARIOS)


#: what :func:`impact_lfd.ablation.ablate` runs ``--task dual_panda`` with
ABLATION_TASK = AblationTask("dual_panda", DEPARTURES, _job, DualPandaParams, _params_to_dict, _scenarios, METRICS)
