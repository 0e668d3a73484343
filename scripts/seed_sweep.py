"""Success table of every scenario and controller over several seeds (the README's tables).

Each seed generates its own 5 demonstrations, learns its own model and runs every
MuJoCo execution; the table counts successes. Writes a JSON file. One job per seed on
the executors ``impact-lfd sweep`` uses (local spawn processes, or --dask ADDRESS); the
demonstrations and models come from the content-hash cache when they are there
(--cache DIR, default $IMPACT_LFD_CACHE else ~/.cache/impact-lfd; --no-cache).
``--set SECTION.KEY=VALUE`` (repeatable) runs the sweep with changed parameters, which the output records
(``params_changed``), for example the README's ``seed_sweep_kd25.json``:

    python scripts/seed_sweep.py --first 0 --seeds 20 --set departures.loop_baumgarte_kd=25 --out kd25.json
"""

import argparse
import json

from impact_lfd.config import apply_overrides
from impact_lfd.errors import InputError, ParameterError
from impact_lfd.io import write_json
from impact_lfd.params import Params
from impact_lfd.pipeline import seed_sweep


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=10, help="run N seeds (default 10)")
    ap.add_argument("--first", type=int, default=0, help="first seed (default 0)")
    ap.add_argument("--workers", type=int, default=None, help="local worker processes (default 2)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS", help="a dask.distributed scheduler's workers instead")
    ap.add_argument("--cache", default=None, metavar="DIR", help="demonstrations/model cache folder")
    ap.add_argument("--no-cache", action="store_true", help="generate and learn afresh; no cache")
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="change a parameter (repeatable)")
    ap.add_argument("--out", default="seed_sweep.json")
    args = ap.parse_args()
    try:
        params = apply_overrides(Params(), args.set)
    except (InputError, ParameterError) as e:
        ap.exit(2, f"seed_sweep.py: {e}\n")
    cache = None if args.no_cache else (args.cache or "default")
    workers = args.workers if args.workers or args.dask else 2
    res = seed_sweep(range(args.first, args.first + args.seeds), params=params, workers=workers, dask=args.dask,
                     cache=cache)
    if args.set:
        res["params_changed"] = dict(kv.split("=", 1) for kv in args.set)
    write_json(args.out, res)
    print(json.dumps({"table": res["table"], "demos": f"{res['demos_success']}/{res['demos_total']}"}, indent=1))
    print("RS / baseline peak velocity error, median [min, max] over the seeds where both runs have a value:")
    for sc, d in res["ratios"].items():
        for b, r in d.items():
            txt = "; ".join(f"{'demonstrated windows' if k.endswith('demonstrated') else 'event windows'} "
                            f"{v['median']:.3f} [{v['min']:.3f}, {v['max']:.3f}] (n = {v['n']})"
                            for k, v in r.items())
            print(f"  {sc:20s} {b:21s} {txt}")
    for r in res["per_seed"]:
        for sc, d in r["executions"].items():
            for ctl, m in d.items():
                if not m["success"]:
                    print(f"seed {r['seed']} {sc} {ctl}: {m['failure']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
