"""RS's second impact phase with each loop point of (4-19): docs/results/loop_point.json (a README table).

    python scripts/loop_point_contact.py [--seeds 10] [--workers 2] [--out docs/results/loop_point.json]

For ``Departures.loop_point`` = ``grasp`` (as written, the default) and ``current``, every seed's
demonstrations are generated and learned, and RS runs in ``nominal``, ``disturbed`` and
``impact_timing_early``; each run's ``impact_phase_contact`` (the first corner through the second
impact phase, which fig. 4-14 of the thesis shows staying in contact) is recorded.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

SCENARIOS = ("nominal", "disturbed", "impact_timing_early")


def job(args):
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import fit_classical, learn
    from impact_lfd.params import Params

    lp, seed = args
    p = Params()
    p = p.replace(departures=p.departures.replace(loop_point=lp))
    demos = generate_demos(5, seed, p, progress=False)
    m = learn(demos, p, provenance={"task": task_statistics(demos, p)})
    m.classical = fit_classical(demos, p)
    out = {}
    for sc in SCENARIOS:
        _, met = run_execution(m, sc, "rs", params=p)
        out[sc] = {"success": met["success"], "second_impact": met["impact_phase_contact"]["second_impact"]}
    return {"loop_point": lp, "seed": seed, "runs": out}


def summarize(rows) -> dict:
    import numpy as np

    out = {}
    for lp in ("grasp", "current"):
        sec = [r["runs"][sc]["second_impact"] for r in rows if r["loop_point"] == lp for sc in r["runs"]]
        ok = [r["runs"][sc]["success"] for r in rows if r["loop_point"] == lp for sc in r["runs"]]
        out[lp] = {"runs": len(sec), "success": float(np.mean(ok)),
                   "separations_median": float(np.median([s["separations"] for s in sec])),
                   "separations_max": int(max(s["separations"] for s in sec)),
                   "contact_fraction_median": float(np.median([s["contact_fraction"] for s in sec])),
                   "duration_ms_median": float(np.median([s["duration_ms"] for s in sec])),
                   "longest_gap_ms_max": float(max(s["longest_gap_ms"] for s in sec)),
                   "largest_separation_mm_max": float(max(s["largest_separation_mm"] for s in sec))}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs/results/loop_point.json"))
    args = ap.parse_args()
    from impact_lfd.io import write_json
    from impact_lfd.pipeline import make_pool

    pool = make_pool(args.workers)
    try:
        rows = list(pool.map(job, [(lp, s) for lp in ("grasp", "current") for s in range(args.seeds)]))
    finally:
        pool.shutdown()
    res = {"seeds": list(range(args.seeds)), "scenarios": list(SCENARIOS), "summary": summarize(rows),
           "rows": rows}
    write_json(args.out, res)
    print(json.dumps(res["summary"], indent=1))


if __name__ == "__main__":
    main()
