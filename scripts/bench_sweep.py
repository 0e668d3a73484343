"""Runs/min of ``impact-lfd sweep`` on 1 and 2 local processes and on a 2-worker dask LocalCluster.

    python scripts/bench_sweep.py MODEL.npz --runs 40 --repeats 3 --out bench_sweep.json

Each repeat runs the same sweep (``--runs`` perturbations of ``default`` x rs,
classical) into a fresh directory on each executor, the executors taking turns
so that a change in the machine's load hits all of them; runs/min is what
``sweep.json`` reports (first job submitted to last row written; the local
pool is spawned in that time, the LocalCluster is started before). The medians
over the repeats go to the output, with every value.
"""

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from impact_lfd import _blas
from impact_lfd.io import write_json


def main() -> int:
    _blas.pin_env()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", type=Path)
    ap.add_argument("--runs", type=int, default=40, help="perturbations per sweep (x 2 controllers)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--space", default="default")
    ap.add_argument("--controllers", default="rs,classical")
    ap.add_argument("--out", type=Path, default=Path("bench_sweep.json"))
    args = ap.parse_args()

    import distributed

    from impact_lfd.sweep import sweep

    kw = dict(space=args.space, controllers=args.controllers, figures=False, progress=False)
    res: dict[str, list[float]] = {"processes_1": [], "processes_2": [], "dask_localcluster_2": []}
    load = [os.getloadavg()]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                     dashboard_address=None) as cluster:
        for r in range(args.repeats):
            for name in res:
                out = Path(tmp) / f"{name}_{r}"
                if name.startswith("dask"):
                    s = sweep(args.model, args.runs, 0, out, dask=cluster.scheduler_address, **kw)
                else:
                    s = sweep(args.model, args.runs, 0, out, workers=int(name[-1]), **kw)
                res[name].append(s["runs_per_min"])
                print(f"repeat {r}: {name} {s['runs_per_min']:.1f} runs/min", file=sys.stderr, flush=True)
                load.append(os.getloadavg())
    med = {k: statistics.median(v) for k, v in res.items()}
    out = {"runs_per_min": {k: {"median": med[k], "all": v} for k, v in res.items()},
           "speedup_2_over_1": med["processes_2"] / med["processes_1"],
           "dask_over_local_2": med["dask_localcluster_2"] / med["processes_2"],
           "runs_per_sweep": args.runs * len(args.controllers.split(",")), "perturbations": args.runs,
           "controllers": args.controllers.split(","), "space": args.space, "repeats": args.repeats,
           "cores": os.cpu_count(), "load_average_1min": [x[0] for x in load],
           "wall_s": time.perf_counter() - t0}
    write_json(args.out, out)
    print(f"1 worker {med['processes_1']:.1f}, 2 workers {med['processes_2']:.1f} "
          f"({out['speedup_2_over_1']:.2f}x), dask LocalCluster 2 workers {med['dask_localcluster_2']:.1f} runs/min "
          f"({out['dask_over_local_2']:.2f}x local); wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
