"""Runs/min of ``impact-lfd sweep`` on 1 and 2 local processes and on a 2-worker dask LocalCluster
(with dask's default worker settings and with ``executors.DASK_COMPUTE_CONFIG``).

    python scripts/bench_sweep.py MODEL.npz --runs 40 --repeats 3 --out bench_sweep.json

Each repeat runs the same sweep (``--runs`` perturbations of ``default`` x rs,
classical) into a fresh directory on each executor, the executors taking turns
so that a change in the machine's load hits all of them; runs/min is what
``sweep.json`` reports (first job submitted to last row written; the local
pool is spawned in that time, the LocalCluster is started before). The medians
over the repeats go to the output, with every value.

The LocalCluster runs only while its own sweeps run: an idle LocalCluster (its
scheduler and two worker processes) takes about a tenth of a core, which a
2-worker local sweep on 2 cores loses and a 1-worker one does not.
``--idle-cluster`` adds ``processes_2_idle_cluster``: 2 local workers with an
idle 2-worker LocalCluster beside them, to measure that.

Where the scaling goes (``profile``): with ``m_k`` the mean wall time of one run
on k workers and ``b_k`` the share of the k workers' time spent in runs (the
rest is start-up, the tail where a worker has no job left, and dispatch),
runs/min(2) / runs/min(1) = 2 x (m_1 / m_2) x (b_2 / b_1) exactly, per repeat.
"""

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager, nullcontext
from pathlib import Path

from impact_lfd import _blas
from impact_lfd.executors import DASK_COMPUTE_CONFIG
from impact_lfd.io import write_json


@contextmanager
def _cluster(config=None):
    """A 2-worker LocalCluster for one sweep (``executors.local_cluster``: ``config`` None is
    DASK_COMPUTE_CONFIG, {} dask's defaults); closed quietly (a worker's last heartbeat may race the
    scheduler's shutdown and log a harmless traceback)."""
    import logging

    from impact_lfd.executors import local_cluster

    cluster = local_cluster(2, config=config)
    try:
        yield cluster
    finally:
        logging.getLogger("distributed").setLevel(logging.CRITICAL)
        cluster.close()
        logging.getLogger("distributed").setLevel(logging.WARNING)


def _profile(out: Path, summary: dict) -> dict:
    """Mean run wall time and the workers' busy share of the sweep's window (from runs.jsonl)."""
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    busy = sum(r["wall_s"] for r in rows)
    window = 60.0 * len(rows) / summary["runs_per_min"]
    return {"mean_run_s": busy / len(rows), "busy_share": busy / (summary["workers"] * window), "window_s": window}


def main() -> int:
    _blas.pin_env()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("model", type=Path)
    ap.add_argument("--runs", type=int, default=40, help="perturbations per sweep (x 2 controllers)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--space", default="default")
    ap.add_argument("--controllers", default="rs,classical")
    ap.add_argument("--idle-cluster", action="store_true",
                    help="also 2 local workers beside an idle LocalCluster (processes_2_idle_cluster)")
    ap.add_argument("--out", type=Path, default=Path("bench_sweep.json"))
    args = ap.parse_args()

    from impact_lfd.sweep import sweep

    kw = dict(space=args.space, controllers=args.controllers, figures=False, progress=False)
    names = ["processes_1", "processes_2", "dask_localcluster_2", "dask_localcluster_2_compute"] + (
        ["processes_2_idle_cluster"] if args.idle_cluster else [])
    res: dict[str, list[float]] = {k: [] for k in names}
    prof: dict[str, list[dict]] = {k: [] for k in names}
    load = [os.getloadavg()]
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for name in names:
                out = Path(tmp) / f"{name}_{r}"
                local = name in ("processes_1", "processes_2")
                with nullcontext() if local else _cluster(None if name.endswith("_compute") else {}) as cluster:
                    if name.startswith("dask"):
                        s = sweep(args.model, args.runs, 0, out, dask=cluster.scheduler_address, **kw)
                    else:
                        s = sweep(args.model, args.runs, 0, out, workers=int(name.split("_")[1]), **kw)
                res[name].append(s["runs_per_min"])
                prof[name].append(_profile(out, s))
                print(f"repeat {r}: {name} {s['runs_per_min']:.1f} runs/min, mean run "
                      f"{prof[name][-1]['mean_run_s']:.3f} s, busy {prof[name][-1]['busy_share']:.3f}",
                      file=sys.stderr, flush=True)
                load.append(os.getloadavg())
    med = {k: statistics.median(v) for k, v in res.items()}
    p1, p2 = prof["processes_1"], prof["processes_2"]
    split = [{"speedup": a["window_s"] / b2["window_s"],
              "run_time_ratio_1_over_2": a["mean_run_s"] / b2["mean_run_s"],
              "busy_share_ratio_2_over_1": b2["busy_share"] / a["busy_share"]} for a, b2 in zip(p1, p2, strict=True)]
    out = {"runs_per_min": {k: {"median": med[k], "all": v} for k, v in res.items()},
           "speedup_2_over_1": med["processes_2"] / med["processes_1"],
           "dask_over_local_2": med["dask_localcluster_2"] / med["processes_2"],
           "dask_compute_over_local_2": med["dask_localcluster_2_compute"] / med["processes_2"],
           "dask_compute_config": DASK_COMPUTE_CONFIG,
           "profile": {k: {key: [x[key] for x in v] for key in ("mean_run_s", "busy_share", "window_s")}
                       for k, v in prof.items()},
           "speedup_split": split,
           "runs_per_sweep": args.runs * len(args.controllers.split(",")), "perturbations": args.runs,
           "controllers": args.controllers.split(","), "space": args.space, "repeats": args.repeats,
           "cores": os.cpu_count(), "load_average_1min": [x[0] for x in load],
           "cluster_beside_local": False, "wall_s": time.perf_counter() - t0}
    if args.idle_cluster:
        out["idle_cluster_over_local_2"] = med["processes_2_idle_cluster"] / med["processes_2"]
    write_json(args.out, out)
    print(f"1 worker {med['processes_1']:.1f}, 2 workers {med['processes_2']:.1f} "
          f"({out['speedup_2_over_1']:.2f}x), dask LocalCluster 2 workers {med['dask_localcluster_2']:.1f} runs/min "
          f"({out['dask_over_local_2']:.2f}x local), with DASK_COMPUTE_CONFIG "
          f"{med['dask_localcluster_2_compute']:.1f} ({out['dask_compute_over_local_2']:.2f}x); wrote {args.out}")
    for s in split:
        print(f"  speedup {s['speedup']:.3f} = 2 x run-time ratio {s['run_time_ratio_1_over_2']:.3f} "
              f"x busy-share ratio {s['busy_share_ratio_2_over_1']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
