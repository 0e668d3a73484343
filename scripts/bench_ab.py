"""Interleaved A/B: this checkout's control loop against an earlier commit's, in one run.

    python scripts/bench_ab.py --base COMMIT [--rounds 5] [--sweep-rounds 2] [--sweep-runs 20] --out AB.json

This machine's speed drifts by up to 1.5x with other tenants' load, so a change of the code is
measured against the previous code taking turns in one run, never against a committed record.
The base commit is checked out into a temporary ``git worktree``; each measurement is a fresh
process that imports one of the two ``src/`` trees (``PYTHONPATH``), with BLAS pinned to one thread:

* ``rollout``: the seed-0 model (made once, by this checkout, and read by both) executes
  ``nominal`` with RS: one warm-up rollout, then ``--repeats`` timed cold ones (the ProMP memo
  cleared before each, as for a model's first execution: ``cold_*``) and ``--repeats`` warm
  ones; per process the minimum rollout wall time and the minimum over the repeats of the
  per-mode step medians (free motion, lifting; only each step's total timed). The minimum is
  the run least hit by the neighbours' load.
* ``sweep``: ``impact-lfd sweep MODEL --runs N --controllers rs,classical --workers 1`` into a
  fresh directory: the sum over its rows of each run's ``wall_s`` (what a sweep worker spends
  per run, as the 1000-run sweep's does) and the command's wall time.

Each round runs base then head; the output keeps every value, the per-round ratios head / base
and their medians. Both trees must produce the same logs (check that separately, with
``tests/golden/golden.py compare``): this times, it does not compare results.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

_CHILD = r"""
import json, os, statistics, sys, time
from impact_lfd import _blas
_blas.pin_env()
import impact_lfd
assert impact_lfd.__file__.startswith(os.environ["AB_SRC"]), impact_lfd.__file__
from impact_lfd.control.controllers import StepTimer
from impact_lfd.execution import run_execution
from impact_lfd.learning import LearnedModel
from impact_lfd.log import FREE, LIFT
from impact_lfd.promp import clear_memo
model = LearnedModel.load(sys.argv[1])
run_execution(model, "nominal", "rs")
out = {}
for kind in ("cold", "warm"):
    ts, fm, lf = [], [], []
    for _ in range(int(sys.argv[2])):
        if kind == "cold":
            clear_memo()                    # a model's first execution (bench's cold run)
        tm = StepTimer(parts=False)
        t0 = time.perf_counter()
        run_execution(model, "nominal", "rs", timer=tm)
        ts.append(time.perf_counter() - t0)
        fm.append(tm.by_mode(FREE)["median"])
        lf.append(tm.by_mode(LIFT)["median"])
    pre = "" if kind == "warm" else "cold_"
    out.update({pre + "rollout_s": min(ts), pre + "free_motion_us": 1e6 * min(fm), pre + "lifting_us": 1e6 * min(lf)})
print(json.dumps(out))
"""


def _env(src: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(src), AB_SRC=str(src), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    return env


def _rollout(src: Path, model: Path, repeats: int) -> dict:
    out = subprocess.run([sys.executable, "-c", _CHILD, str(model), str(repeats)], env=_env(src), check=True,
                         capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _sweep(src: Path, model: Path, runs: int, tmp: Path, tag: str) -> dict:
    out = tmp / f"sweep_{tag}"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "impact_lfd", "sweep", str(model), "--runs", str(runs),
                    "--controllers", "rs,classical", "--workers", "1", "--out", str(out)],
                   env=_env(src), check=True, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rows = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines() if line.strip()]
    return {"command_s": wall, "runs": len(rows), "run_wall_sum_s": sum(r["wall_s"] for r in rows)}


def _ratios(rounds: list[dict], key: str) -> list[float]:
    return [r["head"][key] / r["base"][key] for r in rounds]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", required=True, help="the commit to compare with (e.g. the last one before a change)")
    ap.add_argument("--rounds", type=int, default=5, help="rollout rounds (base, then head), default 5")
    ap.add_argument("--repeats", type=int, default=7, help="timed rollouts per process, default 7")
    ap.add_argument("--sweep-rounds", type=int, default=2, help="sweep rounds, default 2 (0: none)")
    ap.add_argument("--sweep-runs", type=int, default=20, help="perturbations per sweep (x rs, classical)")
    ap.add_argument("--out", type=Path, required=True, help="output .json")
    a = ap.parse_args(argv)
    if a.out.suffix != ".json":
        print(f"bench_ab: output file {a.out} must end in .json", file=sys.stderr)
        return 2
    base = subprocess.run(["git", "rev-parse", "--short", a.base], cwd=ROOT, capture_output=True, text=True)
    if base.returncode != 0:
        print(f"bench_ab: {a.base!r} is not a commit of this repository", file=sys.stderr)
        return 2
    base_c = base.stdout.strip()
    head_c = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "src"], cwd=ROOT, capture_output=True,
                                text=True).stdout.strip())
    from impact_lfd import _blas

    _blas.pin_env()
    from impact_lfd.bench import machine_info, python_loop_ms

    with tempfile.TemporaryDirectory(prefix="bench_ab_") as td:
        tmp = Path(td)
        wt = tmp / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(wt), base_c], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            srcs = {"base": wt / "src", "head": ROOT / "src"}
            model = tmp / "model.npz"
            print(f"bench_ab: the seed-0 model; base {base_c}, head {head_c}{' + changes' if dirty else ''}",
                  file=sys.stderr)
            from impact_lfd.bench import _model

            _, _, m, _ = _model(0)
            m.save(model)
            loop = [python_loop_ms()]
            rounds, sweeps = [], []
            for k in range(a.rounds):
                r = {v: _rollout(srcs[v], model, a.repeats) for v in ("base", "head")}
                rounds.append(r)
                print(f"bench_ab: rollout round {k + 1}/{a.rounds}: base {r['base']['rollout_s']:.3f} s "
                      f"(cold {r['base']['cold_rollout_s']:.3f} s), head {r['head']['rollout_s']:.3f} s "
                      f"(cold {r['head']['cold_rollout_s']:.3f} s)", file=sys.stderr)
            for k in range(a.sweep_rounds):
                r = {v: _sweep(srcs[v], model, a.sweep_runs, tmp, f"{v}{k}") for v in ("base", "head")}
                sweeps.append(r)
                print(f"bench_ab: sweep round {k + 1}/{a.sweep_rounds}: base {r['base']['run_wall_sum_s']:.1f} s, "
                      f"head {r['head']['run_wall_sum_s']:.1f} s of runs", file=sys.stderr)
            loop.append(python_loop_ms())
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=ROOT, capture_output=True)
    rec = {"base": base_c, "head": head_c, "head_dirty": dirty, "repeats": a.repeats,
           "rollout_rounds": rounds, "sweep_rounds": sweeps, "sweep_runs": 2 * a.sweep_runs,
           "median_ratio": {k: statistics.median(_ratios(rounds, k))
                            for k in ("rollout_s", "free_motion_us", "lifting_us", "cold_rollout_s",
                                      "cold_free_motion_us", "cold_lifting_us")},
           "machine": {**machine_info(), "python_loop_ms": loop}}
    if sweeps:
        rec["median_ratio"]["sweep_run_wall"] = statistics.median(_ratios(sweeps, "run_wall_sum_s"))
    from impact_lfd.io import write_json

    write_json(a.out, rec)
    print("bench_ab: head / base, medians over the rounds: " +
          ", ".join(f"{k} {v:.3f}" for k, v in rec["median_ratio"].items()) + f"; wrote {a.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
