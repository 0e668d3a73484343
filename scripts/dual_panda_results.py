"""Measure the dual-Panda slice (issue 16) and write docs/results/dual_panda.json (the README's table).

    PYTHONPATH=src python scripts/dual_panda_results.py

Runs: the scripted grasp-and-lift with the torque-rate limit on and off, RS of a model learned from
``learn.n_demos`` noisy demonstrations (seed 0), and ``bench --task dual_panda`` (quick).
"""

from __future__ import annotations

import json
import platform
from pathlib import Path

import mujoco

from impact_lfd.dual_panda.bench import bench_dual_panda
from impact_lfd.dual_panda.learning import demonstrate, learn, run_rs
from impact_lfd.dual_panda.params import DualPandaParams
from impact_lfd.dual_panda.scripted import run_scripted

KEYS = ("lift_mm", "tilt_deg", "impact_peak_normal_force_N", "impact_phase_ms", "min_normal_force_after_ramp_N",
        "slip_mm", "peak_torque_rate_Nm_per_ms", "lift_step_ms_median")


def main() -> None:
    p = DualPandaParams()
    runs = {"scripted": run_scripted(p),
            "scripted, no torque-rate limit": run_scripted(p.replace(
                controller=p.controller.replace(torque_rate_on=False)))}
    demos = demonstrate(p, seed=0)
    runs["RS (learned)"] = run_rs(p, learn(demos, p))
    out = {"runs": {k: {m: r.metrics.get(m) for m in KEYS} for k, r in runs.items()},
           "n_demos": len(demos), "demos_lifted": sum(int(d.metrics["lift_mm"] > 100) for d in demos),
           "bench": {k: v for k, v in bench_dual_panda(p, quick=True).items() if k != "metrics"},
           "machine": platform.machine(), "mujoco": mujoco.__version__}
    path = Path(__file__).resolve().parents[1] / "docs" / "results" / "dual_panda.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
