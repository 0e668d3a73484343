"""Success of RS over new task instances (box x offset x shelf height offset), conditioned and not.

    PYTHONPATH=src python scripts/generalization_map.py --model MODEL.npz --out DIR [--n 5] [--workers 2]

Writes DIR/generalization.json and DIR/generalization.png (see impact_lfd.generalization).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, help="learned model .npz")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--n", type=int, default=5, help="grid points per axis (default 5)")
    ap.add_argument("--extent", type=float, default=0.10, help="half-width of both axes [m] (default 0.10)")
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    a = ap.parse_args(argv)
    if a.n < 1 or a.workers < 1 or not a.extent > 0:
        ap.error("--n and --workers must be >= 1 and --extent > 0")
    from impact_lfd.generalization import generalization_map, plot_generalization_map

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = generalization_map(a.model, n=a.n, extent=a.extent, workers=a.workers)
    (out / "generalization.json").write_text(json.dumps(res, indent=1) + "\n")
    plot_generalization_map(res, out / "generalization.png")
    s = res["summary"]
    print(f"conditioned {s['conditioned_success']}/{s['cells']}, unconditioned {s['unconditioned_success']}/"
          f"{s['cells']}; within +-5 cm: conditioned {s['conditioned_success_within_5cm']}, unconditioned "
          f"{s['unconditioned_success_within_5cm']} ({time.perf_counter() - t0:.0f} s)")
    print(f"wrote {out / 'generalization.json'} and {out / 'generalization.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
