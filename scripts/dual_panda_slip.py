"""Decompose the dual-Panda slip while held and write docs/results/dual_panda_slip.json (issue 16).

    PYTHONPATH=src python scripts/dual_panda_slip.py [--out PATH]

Scripted task only (nominal box, torque-rate limit on). ``slip_mm`` is the metric of the README's
dual-Panda table (:func:`impact_lfd.dual_panda.scripted.slip_mm`: the largest drift of a plate's
contact-face centre in the box frame, in the plate's plane, from ``grasp_complete`` to
``first_shelf_contact``). Here it is split:

* ``phases``: per plate the drift over the lift, the transport and the lowering, along the plate's x
  (world x, the transport direction) and y (world +z for plate l, -z for r), and the plate's rotation
  about its normal relative to the box;
* ``friction``: per plate the largest |f_t| over the smallest f_N of the held samples (a bound on the
  friction used) against the simulated mu, and
  the normal force's high-frequency content (the standard deviation of its second difference) over
  the transport, which shows the vibration of the box between the plates;
* ``transport``: the slip against the duration of the transport (the default and the previous 0.7 s);
* ``previous_default``: the decomposition at the prototype's contact settings, the defaults before issue
  16's slip target was met (:data:`impact_lfd.dual_panda.params.PROTOTYPE_SETTINGS`: one solref for every
  dimension, no cost on the plates' moments);
* ``contact_timeconst``: the slip against one solref time constant of every dimension of every contact
  pair (``ContactParams.solref``, with ``solreffriction`` MuJoCo's (0, 0): the prototype's form);
* ``friction_timeconst``: the slip against the time constant of the pairs' frictional dimensions only
  (``ContactParams.solreffriction``), the normal dimension's solref at its default;
* ``normal_timeconst``: the slip against the normal dimension's time constant (``ContactParams.solref``),
  the frictional dimensions' at their default;
* ``other_contact``: the slip with one other contact setting changed (:data:`OTHER_CONTACT`: impratio,
  mu, solimp, condim), none of which sets the frictional dimensions' time constant.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import mujoco
import numpy as np

from impact_lfd.dual_panda.control import LIFT
from impact_lfd.dual_panda.params import PROTOTYPE_SETTINGS, DualPandaParams
from impact_lfd.dual_panda.robot import PandaRobot, rot_log
from impact_lfd.dual_panda.scripted import plates_in_box_frame, run_scripted

TRANSPORTS = (0.7, 1.0, 1.4, 2.0, 2.8)
TIMECONSTS = (0.003, 0.005, 0.01, 0.02)
FRICTION_TIMECONSTS = (0.001, 0.002, 0.003, 0.005, 0.01)
NORMAL_TIMECONSTS = (0.01, 0.015, 0.02)
#: one ContactParams field changed at a time
OTHER_CONTACT = ({"impratio": 1000.0}, {"mu": 2.0}, {"solimp": (0.95, 0.99, 0.001)}, {"condim": 4})


def _r(x, n=3):
    if isinstance(x, list | tuple | np.ndarray):
        return [_r(v, n) for v in x]
    x = float(x)
    return round(x, n) if math.isfinite(x) else None


def decompose(run, params: DualPandaParams) -> dict:
    """Per-phase drift, rotation about the normal, friction use and normal-force vibration of one run."""
    robot = PandaRobot(params, run_model(run))
    idx = np.flatnonzero(run.mode == LIFT)
    t = run.t[idx]
    pts, rots = plates_in_box_frame(run, robot, idx)
    R0 = rots[0]
    dp = np.einsum("kji,tkj->tki", R0, pts - pts[0])            # drift in each plate's initial frame
    turn = np.array([[rot_log(R0[k].T @ rots[j][k])[2] for k in range(2)] for j in range(len(idx))])
    sp = params.script
    tg, ts = run.events["grasp_complete"], run.events["first_shelf_contact"]
    bounds = {"lift": (tg, tg + sp.t_lift), "transport": (tg + sp.t_lift, tg + sp.t_lift + sp.t_transport),
              "lowering": (tg + sp.t_lift + sp.t_transport, ts)}
    phases = {}
    for name, (a, b) in bounds.items():
        sel = np.flatnonzero((t >= a - 1e-9) & (t <= b + 1e-9))
        i0, i1 = sel[0], sel[-1]
        phases[name] = {"t_s": _r([a, b]),
                        "drift_x_mm": _r(1e3 * (dp[i1, :, 0] - dp[i0, :, 0])),
                        "drift_y_mm": _r(1e3 * (dp[i1, :, 1] - dp[i0, :, 1])),
                        "turn_about_normal_deg": _r(np.degrees(turn[i1] - turn[i0]))}
    W = run.wrench[idx]
    fN, ft = W[:, :, 2], np.linalg.norm(W[:, :, :2], axis=2)
    a, b = bounds["transport"]
    tr = (t >= a) & (t <= b)
    hf = np.diff(fN[tr], 2, axis=0)
    return {"slip_mm": _r(run.metrics["slip_mm"]), "normal_drift_mm": _r(run.metrics["normal_drift_mm"]),
            "phases": phases,
            "friction": {"mu": params.contact.mu,
                         "ft_over_fN_max": _r(ft.max(axis=0) / np.maximum(fN.min(axis=0), 1e-9)),
                         "ft_max_N": _r(ft.max(axis=0), 2), "fN_min_N": _r(fN.min(axis=0), 2),
                         "transport_fN_second_difference_std_N": _r(hf.std(axis=0))}}


def run_model(run):
    from impact_lfd.dual_panda.model import build_model

    return build_model(run.params)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    p = DualPandaParams()
    t_start = time.perf_counter()

    def scripted(params):
        r = run_scripted(params)
        r.params = params
        return r

    out = {"default": decompose(scripted(p), p)}
    old = p.replace(script=p.script.replace(t_transport=0.7))
    out["transport_0.7s"] = decompose(scripted(old), old)
    prev = p.replace(contact=p.contact.replace(**PROTOTYPE_SETTINGS["contact"]),
                     controller=p.controller.replace(**PROTOTYPE_SETTINGS["controller"]))
    out["previous_default"] = decompose(scripted(prev), prev)
    out["previous_default_settings"] = {g: {k: list(v) if isinstance(v, tuple) else v for k, v in kv.items()}
                                        for g, kv in PROTOTYPE_SETTINGS.items()}
    def row(params, **label) -> dict:
        """One scripted run with changed parameters: its label, slip, success and reason."""
        r = scripted(params)
        return {**label, "slip_mm": _r(r.metrics["slip_mm"]), "success": bool(r.success), "reason": r.reason}

    c = p.contact
    out["transport"] = [row(p.replace(script=p.script.replace(t_transport=T)), t_transport_s=T) for T in TRANSPORTS]
    out["contact_timeconst"] = [row(p.replace(contact=c.replace(solref=(tc, c.solref[1]), solreffriction=(0.0, 0.0))),
                                    solref_timeconst_s=tc) for tc in TIMECONSTS]
    out["friction_timeconst"] = [row(p.replace(contact=c.replace(solreffriction=(tc, c.solref[1]))),
                                     solreffriction_timeconst_s=tc) for tc in FRICTION_TIMECONSTS]
    out["normal_timeconst"] = [row(p.replace(contact=c.replace(solref=(tc, c.solref[1]))), solref_timeconst_s=tc)
                               for tc in NORMAL_TIMECONSTS]
    out["other_contact"] = [row(p.replace(contact=c.replace(**change)),
                                change={k: list(v) if isinstance(v, tuple) else v for k, v in change.items()})
                            for change in OTHER_CONTACT]
    out["t_transport_default_s"] = p.script.t_transport
    out["solref_default"] = list(p.contact.solref)
    out["solreffriction_default"] = list(p.contact.solreffriction)
    out["wall_s"] = round(time.perf_counter() - t_start, 1)
    out["mujoco"] = mujoco.__version__
    path = Path(a.out) if a.out else Path(__file__).resolve().parents[1] / "docs" / "results" / "dual_panda_slip.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path} ({out['wall_s']} s)")


if __name__ == "__main__":
    main()
