"""Measure the dual-Panda task and write docs/results/dual_panda.json (the README's dual-panda tables).

    PYTHONPATH=src python scripts/dual_panda_results.py [--seeds 0-9] [--quick]

Runs:

* ``runs``: the scripted task (grasp, lift, place) with the torque-rate limit on and off, the lift-only
  task of the first slice, and RS of the seed-0 model;
* ``seeds``: per seed, ``learn.n_demos`` noisy demonstrations (each must succeed), learning, and RS in
  every scenario of :mod:`impact_lfd.dual_panda.scenarios`;
* ``baselines``: RS, ``classical_interim`` and the textbook ``classical`` on the nominal scenario of every
  seed, with the torque-rate limit on and off;
* ``scenarios``: the three controllers in every scenario of seed 0 (limit on);
* ``bench``: ``bench --task dual_panda --quick``.

``--quick`` (seeds 0-1, for a smoke test) does not write the committed file unless ``--out`` is given.
``--set GROUP.KEY=VALUE`` measures changed parameters, for example the README's impratio comparison:

    PYTHONPATH=src python scripts/dual_panda_results.py --set contact.impratio=1 \
        --out docs/results/dual_panda_impratio1.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from pathlib import Path

import mujoco
import numpy as np

from impact_lfd.config import apply_overrides
from impact_lfd.dual_panda.bench import bench_dual_panda
from impact_lfd.dual_panda.commands import params_to_dict
from impact_lfd.dual_panda.learning import CONTROLLERS, demonstrate, learn, run_controller, run_scenario
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.scenarios import SCENARIOS
from impact_lfd.dual_panda.scripted import run_scripted

KEYS = ("lift_mm", "tilt_deg", "impact_peak_normal_force_N", "impact_phase_ms", "min_normal_force_after_ramp_N",
        "slip_mm", "peak_torque_rate_Nm_per_ms", "lift_step_ms_median")
#: per execution: success and the numbers of the baseline and scenario tables
EXEC_KEYS = ("success", "reason", "first_plate", "plate_contact_times", "first_edge", "edge_contact_times",
             "min_normal_force_after_ramp_N", "slip_mm", "peak_torque_rate_Nm_per_ms",
             "peak_torque_rate_at_switches_Nm_per_ms", "peak_torque_at_switches_Nm",
             "peak_position_error_near_impacts_m", "peak_velocity_error_near_impacts_mps", "place_dx_mm",
             "place_bottom_mm", "placement_error_mm", "impact_peak_normal_force_N", "shelf_peak_force_N", "t_placed")


def _clean(v):
    if isinstance(v, float | np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def _exec(run, learned) -> dict:
    m = dict(run.metrics)
    m["success"], m["reason"] = bool(run.success), run.reason
    if learned.final_box_mean is not None and run.success:
        # the planar task's placement error: the final box position against the demonstrations' mean (x, y)
        m["placement_error_mm"] = 1e3 * float(np.linalg.norm(run.q[-1, :2] - learned.final_box_mean[:2]))
    return {k: _clean(m.get(k)) for k in EXEC_KEYS}


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def _median(rows: list[dict], key: str):
    x = [r[key] for r in rows if r.get(key) is not None]
    return float(np.median(x)) if x else None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--set", action="append", default=[], metavar="GROUP.KEY=VALUE",
                    help="change a DualPandaParams parameter (repeatable), e.g. --set contact.impratio=1; the "
                         "record says which (params_changed)")
    ap.add_argument("--bench-only", action="store_true",
                    help="re-measure only the 'bench' block of the existing record (on a quiet machine), with "
                         "its own load average; the other numbers stay")
    a = ap.parse_args(argv)
    if a.bench_only:
        return _bench_only(Path(a.out) if a.out else
                           Path(__file__).resolve().parents[1] / "docs" / "results" / "dual_panda.json")
    seeds = [0, 1] if a.quick else _seeds(a.seeds)
    p = apply_overrides(DualPandaParams(), a.set)
    off = p.replace(controller=p.controller.replace(torque_rate_on=False))
    t_start = time.perf_counter()
    load_start = os.getloadavg()
    runs = {"scripted": run_scripted(p), "scripted, no torque-rate limit": run_scripted(off),
            "scripted lift only": run_scripted(p.replace(script=p.script.replace(place=False)))}
    per_seed, baselines, scen0 = [], {c: {"limit on": [], "limit off": []} for c in CONTROLLERS}, {}
    for seed in seeds:
        t0 = time.perf_counter()
        demos = demonstrate(p, seed=seed)          # raises if a demonstration fails
        model = learn(demos, p)
        row = {"seed": seed, "demos": len(demos), "demos_succeeded": sum(bool(d.success) for d in demos),
               "rs": {}}
        for sc in SCENARIOS:
            r = run_scenario(p, model, sc, "rs")
            row["rs"][sc] = _exec(r, model)
            if seed == seeds[0]:
                scen0.setdefault(sc, {})["rs"] = row["rs"][sc]
                scen0[sc]["description"] = r.metrics["scenario_description"]
                if sc == "nominal":
                    runs["RS (learned)"] = r
                for c in CONTROLLERS:
                    if c != "rs":
                        scen0[sc][c] = _exec(run_scenario(p, model, sc, c), model)
        for c in CONTROLLERS:
            baselines[c]["limit on"].append(row["rs"]["nominal"] if c == "rs" else
                                            (scen0["nominal"][c] if seed == seeds[0] else
                                             _exec(run_controller(p, model, c), model)))
            baselines[c]["limit off"].append(_exec(run_controller(off, model, c), model))
        per_seed.append(row)
        ok = sum(v["success"] for v in row["rs"].values())
        print(f"seed {seed}: {row['demos_succeeded']}/{row['demos']} demos, RS {ok}/{len(SCENARIOS)} scenarios "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
    summary = {
        "seeds": seeds,
        "demos_succeeded": sum(r["demos_succeeded"] for r in per_seed),
        "demos": sum(r["demos"] for r in per_seed),
        "rs_success": {sc: sum(r["rs"][sc]["success"] for r in per_seed) for sc in SCENARIOS},
        "rs_failures": [[r["seed"], sc, r["rs"][sc]["reason"]] for r in per_seed for sc in SCENARIOS
                        if not r["rs"][sc]["success"]],
        "rs_peak_torque_rate_max_Nm_per_ms": max(r["rs"][sc]["peak_torque_rate_Nm_per_ms"] for r in per_seed
                                                 for sc in SCENARIOS),
    }
    base_summary = {}
    for c, lim in baselines.items():
        base_summary[c] = {}
        for k, rows in lim.items():
            base_summary[c][k] = {"success": sum(r["success"] for r in rows), "runs": len(rows),
                                  "failures": sorted({str(r["reason"]).split(" at t =")[0] for r in rows
                                                      if not r["success"]})}
            for key in ("peak_torque_rate_Nm_per_ms", "peak_torque_rate_at_switches_Nm_per_ms",
                        "peak_torque_at_switches_Nm", "peak_velocity_error_near_impacts_mps",
                        "peak_position_error_near_impacts_m", "min_normal_force_after_ramp_N", "slip_mm",
                        "placement_error_mm"):
                base_summary[c][k][key + "_median"] = _median(rows, key)
    out = {"runs": {k: {m: _clean(r.metrics.get(m)) for m in KEYS + ("success", "place_dx_mm", "place_bottom_mm",
                                                                       "shelf_peak_force_N")}
                    for k, r in runs.items()},
           "n_demos": per_seed[0]["demos"], "demos_lifted": per_seed[0]["demos_succeeded"],
           "seeds": summary, "per_seed": per_seed, "baselines": base_summary, "scenarios_seed0": scen0,
           "bench": {k: v for k, v in bench_dual_panda(p, quick=True).items() if k != "metrics"},
           "params_changed": dict(kv.split("=", 1) for kv in a.set),
           # every setting the record was measured with (the defaults change; params_changed is relative to them)
           "params": params_to_dict(p),
           "wall_s": time.perf_counter() - t_start,
           "load_average": {"start": list(load_start), "end": list(os.getloadavg()), "cores": os.cpu_count()},
           "machine": platform.machine(), "mujoco": mujoco.__version__}
    path = Path(a.out) if a.out else (None if a.quick else
                                      Path(__file__).resolve().parents[1] / "docs" / "results" / "dual_panda.json")
    text = json.dumps(out, indent=1) + "\n"
    if path is None:
        print(text[:2000])
        return
    path.write_text(text)
    print(f"wrote {path}")


def _bench_only(path: Path) -> None:
    out = json.loads(path.read_text())
    load = [os.getloadavg()[0]]
    out["bench"] = {k: v for k, v in bench_dual_panda(DualPandaParams()).items() if k != "metrics"}
    load.append(os.getloadavg()[0])
    out["bench"]["load_average_1min"] = load
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote the bench of {path}: lifting step {out['bench']['lift_step_ms_median']:.3f} ms median, "
          f"load {load[0]:.1f} -> {load[1]:.1f}")


if __name__ == "__main__":
    main()
