"""Rewrite the README's result tables from docs/results/ (and optionally refresh docs/results/ first).

    python scripts/render_readme.py                      # re-render the tables
    python scripts/render_readme.py --check              # exit 1 if the README differs
    python scripts/render_readme.py --from-run DIR --sweeps A.json B.json --ablation ABL/ablation.json \
        [--detect DET/detect.json] [--detect-samples DET_SAMPLES/detect.json]
        # slim a reproduce run (DIR/summary.json, DIR/validation/validate.json), two seed
        # sweeps (scripts/seed_sweep.py) and an ablation into docs/results/, then re-render
    python scripts/render_readme.py --robustness DEFAULT_DIR TIMING_DIR --scaling BENCH.json
        # slim two 'impact-lfd sweep' outputs (--space default, --space timing) and
        # scripts/bench_sweep.py's output into docs/results/, then re-render
    python scripts/render_readme.py --dual-panda-sweep SWEEP_DIR --dual-panda-ablation ABL_DIR/ablation.json
        # slim the dual-Panda sweep and ablation into docs/results/, then re-render; they were made by
        #   impact-lfd demos --task dual_panda --n 5 --seed 0 --out DP/demos.npz
        #   impact-lfd learn --task dual_panda DP/demos.npz --out DP/model.npz
        #   impact-lfd sweep --task dual_panda DP/model.npz --runs 50 --workers 1 --out SWEEP_DIR
        #   impact-lfd ablate --task dual_panda --seeds 0..1 --workers 1 --out ABL_DIR
"""

import argparse
import json
import sys
from pathlib import Path

from impact_lfd import results
from impact_lfd.io import write_json

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"


def _last_commit(path: Path) -> str | None:
    """The short hash of the last commit that changed ``path`` (None outside a git checkout)."""
    import subprocess

    try:
        out = subprocess.run(["git", "log", "-1", "--format=%h", "--", str(path)], cwd=ROOT, capture_output=True,
                             text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return out or None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="do not write; exit 1 if the README is out of date")
    ap.add_argument("--from-run", type=Path, help="a finished 'impact-lfd reproduce' output directory")
    ap.add_argument("--alt-sweep", type=Path, metavar="SEEDS_0-19_SET",
                    help="a seed sweep with changed parameters (scripts/seed_sweep.py --seeds 20 --set ...)")
    ap.add_argument("--sweeps", type=Path, nargs=2, metavar=("SEEDS_0-9", "SEEDS_10-19"),
                    help="the two seed-sweep JSON files")
    ap.add_argument("--ablation", type=Path, help="DIR/ablation.json of 'impact-lfd ablate --seeds 0..19'")
    ap.add_argument("--main-job", type=Path, help="the output directory of a fresh 'impact-lfd reproduce' "
                                                   "(with videos)")
    ap.add_argument("--promp-run", type=Path,
                    help="a finished 'impact-lfd reproduce --ref-acceleration promp' directory")
    ap.add_argument("--as-written", type=Path, help="validate.json of 'impact-lfd validate --variant as_written'")
    ap.add_argument("--detect", type=Path, help="DIR/detect.json of 'impact-lfd detect-eval --seeds 0..19'")
    ap.add_argument("--detect-samples", type=Path,
                    help="DIR/detect.json of the same with --set detector.observer_learn=samples")
    ap.add_argument("--robustness", type=Path, nargs=2, metavar=("DEFAULT_DIR", "TIMING_DIR"),
                    help="the output directories of 'impact-lfd sweep --space default' and '--space timing'")
    ap.add_argument("--scaling", type=Path, help="the output of scripts/bench_sweep.py")
    ap.add_argument("--bench", type=Path, metavar="FILE.json",
                    help="a new 'impact-lfd bench' record (the one it replaces is kept in its 'earlier')")
    ap.add_argument("--sweep-1000", type=Path, metavar="DIR",
                    help="the output directory of a fresh 'impact-lfd sweep --runs 500 --controllers rs,classical'")
    ap.add_argument("--detector-runs", type=Path, nargs=2, metavar=("CLEAN_DIR", "NOISY_DIR"),
                    help="the outputs of 'impact-lfd reproduce --detector observer --no-video' without and with "
                         "--sensor-noise 1e-4,1e-3")
    ap.add_argument("--detector-runs-earlier", type=Path, nargs="*", metavar="DIR", default=[],
                    help="with --detector-runs: earlier noisy runs (other settings) kept beside them")
    ap.add_argument("--dual-panda-sweep", type=Path, metavar="DIR",
                    help="the output directory of 'impact-lfd sweep --task dual_panda'")
    ap.add_argument("--dual-panda-ablation", type=Path, metavar="FILE",
                    help="DIR/ablation.json of 'impact-lfd ablate --task dual_panda'")
    args = ap.parse_args()
    if args.dual_panda_sweep:
        from impact_lfd.rows import read_rows

        d = args.dual_panda_sweep
        write_json(RESULTS / results.FILES["dual_panda_sweep"],
                   results.slim_dual_panda_sweep(json.loads((d / "sweep.json").read_text()),
                                                 json.loads((d / "analysis.json").read_text()),
                                                 read_rows(d / "runs.jsonl")))
    if args.dual_panda_ablation:
        write_json(RESULTS / results.FILES["dual_panda_ablation"],
                   results.slim_ablation(json.loads(args.dual_panda_ablation.read_text())))
    if args.main_job:
        import os

        sm = json.loads((args.main_job / "summary.json").read_text())
        w = sm["wall_time_s"]
        write_json(RESULTS / results.FILES["main_job"],
                   {"total_s": w["total"], "videos_s": w.get("videos"), "cores": os.cpu_count(),
                    "videos": len((sm.get("videos") or {}).get("files") or {}), "complete": sm["complete"],
                    "package_version": sm.get("package_version")})
    if args.promp_run:
        write_json(RESULTS / results.FILES["promp_acceleration"],
                   results.slim_summary(json.loads((args.promp_run / "summary.json").read_text())))
    if args.as_written:
        write_json(RESULTS / results.FILES["validate_as_written"],
                   results.slim_validation(json.loads(args.as_written.read_text())))
    if (args.from_run or args.sweeps or args.alt_sweep or args.ablation or args.detect or args.robustness
            or args.scaling):
        RESULTS.mkdir(parents=True, exist_ok=True)
    if args.from_run:
        s = json.loads((args.from_run / "summary.json").read_text())
        write_json(RESULTS / results.FILES["reproduce"], results.slim_summary(s))
        v = json.loads((args.from_run / "validation" / "validate.json").read_text())
        write_json(RESULTS / results.FILES["validate"], results.slim_validation(v))
    if args.sweeps:
        for key, path in zip(("seeds_a", "seeds_b"), args.sweeps, strict=True):
            write_json(RESULTS / results.FILES[key], results.slim_sweep(json.loads(path.read_text())))
    if args.alt_sweep:
        write_json(RESULTS / results.FILES["seeds_alt"], results.slim_sweep(json.loads(args.alt_sweep.read_text())))
    if args.ablation:
        write_json(RESULTS / results.FILES["ablation"], results.slim_ablation(json.loads(args.ablation.read_text())))
    if args.detect:
        write_json(RESULTS / results.FILES["detect"], results.slim_detect(json.loads(args.detect.read_text())))
    if args.detect_samples:
        write_json(RESULTS / results.FILES["detect_samples"],
                   results.slim_detect(json.loads(args.detect_samples.read_text())))
    if args.robustness:
        for key, d in zip(("sweep_default", "sweep_timing"), args.robustness, strict=True):
            write_json(RESULTS / results.FILES[key],
                       results.slim_robustness(json.loads((d / "sweep.json").read_text()),
                                               json.loads((d / "analysis.json").read_text())))
    if args.scaling:
        # the record replaced stays in the new one's "earlier" list (its headline numbers)
        path = RESULTS / results.FILES["sweep_scaling"]
        old = json.loads(path.read_text()) if path.exists() else None
        write_json(path, results.with_earlier(json.loads(args.scaling.read_text()), old, _last_commit(path)))
    if args.bench:
        path = RESULTS / results.FILES["bench"]
        old = json.loads(path.read_text()) if path.exists() else None
        write_json(path, results.with_earlier(json.loads(args.bench.read_text()), old, _last_commit(path),
                                              results.bench_headline))
    if args.sweep_1000:
        d = args.sweep_1000
        # the record replaced stays in the new one's "earlier" list (its headline numbers)
        path = RESULTS / results.FILES["sweep_1000"]
        old = json.loads(path.read_text()) if path.exists() else None
        new = results.slim_sweep_timed(json.loads((d / "sweep.json").read_text()),
                                       json.loads((d / "analysis.json").read_text()))
        write_json(path, results.with_earlier(new, old, _last_commit(path), results.sweep_timed_headline))
    if args.detector_runs:
        rec = {k: results.slim_detector_run(json.loads((d / "summary.json").read_text()))
               for k, d in zip(("clean", "noisy"), args.detector_runs, strict=True)}
        rec["earlier"] = [results.slim_detector_run(json.loads((d / "summary.json").read_text()))
                          for d in args.detector_runs_earlier]
        write_json(RESULTS / results.FILES["detector_pipeline"], rec)
    readme = (ROOT / "README.md").read_text()
    new = results.render(readme, results.load(RESULTS))
    if args.check:
        if new != readme:
            print("README.md result tables are out of date: run python scripts/render_readme.py", file=sys.stderr)
            return 1
        return 0
    (ROOT / "README.md").write_text(new)
    print(f"rendered {len(results.marked(new))} tables into README.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
