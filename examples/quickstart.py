"""The IA-LfD pipeline from Python, in a few calls (see the README, "Python API").

    python examples/quickstart.py [--out DIR] [--seed S]

Generates 5 demonstrations, learns one ProMP per mode, runs reference spreading
and the textbook time-indexed baseline in the nominal task, prints their
metrics and saves everything to DIR (default ``quickstart_out``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import impact_lfd as il


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="quickstart_out")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    demos = il.generate_demos(n=5, seed=args.seed)                     # a DemoSet of RolloutLogs
    print(demos)
    model = il.learn(demos)                                            # one ProMP per mode + the baseline's
    il.save(demos, out / "demos.npz")
    il.save(model, out / "model.npz")

    # the learned parameters can be changed before an execution, e.g. the task gains:
    params = il.Params()
    for controller in ("rs", "classical"):
        log, m = il.execute(model, scenario="nominal", controller=controller, params=params)
        peak = m["peak_error_near_impacts"]["velocity"]
        print(f"{controller:>10s}: success {m['success']}, peak velocity error near impacts "
              f"{'--' if peak is None else f'{peak:.3f}'} m/s")
        il.save(log, out / f"{controller}.npz")

    log = il.load(out / "rs.npz")
    cols = log.columns()                                               # or log.to_dataframe() with pandas
    print(f"rs.npz: {len(log)} samples, columns {', '.join(list(cols)[:6])}, ...")


if __name__ == "__main__":
    main()
