"""ODE vs MuJoCo agreement for every value of every departure: docs/results/departure_agreement.json.

    python scripts/departure_agreement.py [--workers 2] [--out docs/results/departure_agreement.json]

For each departure of ``impact_lfd.ablation.DEPARTURES`` and each value on its grid, with the
others at their defaults, the closed-loop ``task`` case of ``impact-lfd validate`` (the same
demonstration reference on both plants) runs on the ODE model of eq. 4-2 and on MuJoCo, and
the agreement is recorded: success on each plant, the largest event-time difference, the
final box position and angle differences. The README renders it as a table.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def job(args):
    from impact_lfd.ablation import DEPARTURES
    from impact_lfd.params import Params
    from impact_lfd.validate import run_case

    name, value = args
    d = DEPARTURES[name]
    p = d.apply(Params(), value)
    res, _ = run_case("task", p)
    a = res["agreement"]
    return {"departure": name, "value": value, "unit": d.unit, "chosen": value == d.current(Params()),
            "success": {pl: res[pl]["success"] for pl in ("ode", "mujoco")},
            "max_event_time_difference_s": a["max_event_time_difference_s"],
            "final_position_difference_m": a["final_position_difference_m"],
            "final_angle_difference_deg": a["final_angle_difference_deg"], "same_orders": a["same_orders"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs/results/departure_agreement.json"))
    args = ap.parse_args()
    from impact_lfd.ablation import DEPARTURES
    from impact_lfd.io import write_json
    from impact_lfd.pipeline import make_pool

    todo = [(n, v) for n, d in DEPARTURES.items() for v in d.values]
    pool = make_pool(args.workers)
    try:
        rows = list(pool.map(job, todo))
    finally:
        pool.shutdown()
    write_json(args.out, {"case": "task", "rows": rows})
    for r in rows:
        print(r["departure"], r["value"], r["success"], r["max_event_time_difference_s"])


if __name__ == "__main__":
    main()
