"""What the Baumgarte term of the kinematic loops (4-19) buys: docs/results/baumgarte.json (a README table).

    python scripts/baumgarte_residual.py [--seeds 20] [--workers 2] [--out docs/results/baumgarte.json]

Without the term every demonstration and RS run still succeeds (the ablation), so the question is what
it changes in the data the ProMPs learn. For each value of the ablation's ``baumgarte_kd`` grid and each
seed, the seed's 5 demonstrations are generated and learned, with every other setting at its default:

* ``force_fit_residual_pct``: the RMS fit residual of the normal forces lambda_N1, lambda_N2 in mode 1,
  as a percentage of their range (``learning.diagnostics``; the larger of the two);
* ``grip_drift_mm``: the largest change, while lifting, of an end effector's position along the box's
  side relative to its position at ``grasp_complete`` (the relative drift the term is there to stop),
  over the 5 demonstrations.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

#: the learning target of the forces' fit residual [% of the range] (the README's learning section)
TARGET_PCT = 2.0


def job(args):
    import numpy as np

    from impact_lfd.ablation import DEPARTURES
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.kinematics import R_AB
    from impact_lfd.learning import learn
    from impact_lfd.learning.diagnostics import diagnostics
    from impact_lfd.params import Params

    kd, seed = args
    p = DEPARTURES["baumgarte_kd"].apply(Params(), kd)
    demos = generate_demos(5, seed, p, progress=False)
    m = learn(demos, p, provenance={"task": task_statistics(demos, p)})
    sig = diagnostics(m, demos)["modes"]["1"]["signals"]
    res = max(100 * s["rms_residual"] / s["range"] for k, s in sig.items() if k.startswith("lambda_N"))
    drift = 0.0
    for lg in demos:
        g, s1 = lg.events["grasp_complete"], lg.events["first_shelf_contact"]
        if not (math.isfinite(g) and math.isfinite(s1)):
            continue
        k = (lg.t >= g) & (lg.t < s1)
        q = lg.q[k]
        # each end effector's box-frame y (along the box's side) relative to its value at the grasp
        for j in (0, 1):
            d = q[:, 3 + 2 * j: 5 + 2 * j] - q[:, 0:2]
            y = np.array([(R_AB(th).T @ v)[1] for th, v in zip(q[:, 2], d, strict=True)])
            drift = max(drift, float(np.abs(y - y[0]).max()))
    return {"kd": kd, "seed": seed, "demo_success": [bool(lg.success) for lg in demos],
            "force_fit_residual_pct": res, "grip_drift_mm": 1e3 * drift}


def summarize(rows, values) -> dict:
    import numpy as np

    out = {}
    for v in values:
        r = [x for x in rows if x["kd"] == v]
        res = [x["force_fit_residual_pct"] for x in r]
        dr = [x["grip_drift_mm"] for x in r]
        out[str(v)] = {"seeds": len(r), "demo_success": float(np.mean([s for x in r for s in x["demo_success"]])),
                       "force_fit_residual_pct_median": float(np.median(res)),
                       "force_fit_residual_pct_max": float(np.max(res)),
                       "seeds_over_target": int(sum(x > TARGET_PCT for x in res)),
                       "grip_drift_mm_median": float(np.median(dr)), "grip_drift_mm_max": float(np.max(dr))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs/results/baumgarte.json"))
    args = ap.parse_args()
    from impact_lfd.ablation import DEPARTURES
    from impact_lfd.io import write_json
    from impact_lfd.params import Params
    from impact_lfd.pipeline import make_pool

    values = list(DEPARTURES["baumgarte_kd"].values)
    pool = make_pool(args.workers)
    try:
        rows = list(pool.map(job, [(v, s) for v in values for s in range(args.seeds)]))
    finally:
        pool.shutdown()
    res = {"seeds": list(range(args.seeds)), "values": values, "target_pct": TARGET_PCT,
           "chosen": DEPARTURES["baumgarte_kd"].current(Params()), "summary": summarize(rows, values), "rows": rows}
    write_json(args.out, res)
    print(json.dumps(res["summary"], indent=1))


if __name__ == "__main__":
    main()
