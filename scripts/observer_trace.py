"""One event of the ``observer`` sample by sample beside the contact readout it never reads.

    python scripts/observer_trace.py --seed 13 --run "demo 4" --event grasp_complete
    python scripts/observer_trace.py --seed 4 --run "demo 2" --event placed
    python scripts/observer_trace.py --seed 7 --run reversed --event first_shelf_contact
    python scripts/observer_trace.py --seed 11 --run "demo 4" --event placed --disagreements

``--run``: ``demo K`` (the seed's K-th demonstration) or an RS scenario (the model learned from the seed's
demonstrations), as detect-eval names its runs. The observer's thresholds are learned from the seed's
demonstrations (:func:`impact_lfd.detectors.learn_observer_thresholds`), as in detect-eval. Printed, per
sample from 30 ms before the earlier of the reference and the detected event to just after the later:
the indentations delta and the simulator's normal forces of the event's two contacts (end effectors for
first_ee_contact and grasp_complete, corners otherwise), the observer's estimates (the period's mean push
or corner force), and which of them count as on for the observer (estimate above its threshold) and for
the reference (delta > 0 at the sample). A diagnostic; no committed result depends on it.
"""

from __future__ import annotations

import argparse

import numpy as np


def main(argv=None) -> None:
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.detectors import MomentumObserver, learn_observer_thresholds
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import learn
    from impact_lfd.log import EVENTS
    from impact_lfd.params import Params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--run", required=True, help="'demo K' or an RS scenario")
    ap.add_argument("--event", required=True, choices=EVENTS)
    ap.add_argument("--disagreements", action="store_true",
                    help="print only the samples where the observer and the reference read the contacts differently")
    ap.add_argument("--learn", choices=("events", "samples"), default=None,
                    help="the thresholds' objective (DetectorParams.observer_learn; default: the package's)")
    args = ap.parse_args(argv)
    params = Params()
    if args.learn:
        params = params.replace(detector=params.detector.replace(observer_learn=args.learn))
    demos = generate_demos(params.demo.n_demos, args.seed, params, "mujoco", progress=False)
    if args.run.startswith("demo "):
        lg = list(demos)[int(args.run.split()[1])]
    else:
        model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
        lg, _ = run_execution(model, args.run, "rs", "mujoco", params)
    thr = learn_observer_thresholds(demos, params)
    ee = args.event in ("first_ee_contact", "grasp_complete")
    j0, th = (0, thr[0]) if ee else (2, thr[1])
    det = MomentumObserver(params, thresholds=thr)
    # a second observer only estimates, so that the printed estimates go on past the detector's last event
    # (the detector itself stops estimating once it has seen `placed`)
    estimator = MomentumObserver(params, thresholds=thr)
    est = np.zeros((len(lg), 2))
    for k in range(len(lg)):
        u = None if k == 0 else lg.u[k - 1]
        det.observe(float(lg.t[k]), lg.q[k], lg.qd[k], None, u)
        push, corner = estimator.estimates(np.asarray(lg.q[k], float), np.asarray(lg.qd[k], float),
                                           None if u is None else np.asarray(u, float))
        est[k] = push if ee else corner
    ref, got = lg.events[args.event], det.events[args.event]
    print(f"seed {args.seed}, {args.run}, {args.event}: reference {ref:.3f} s, observer {got:.3f} s "
          f"({(got - ref) * 1e3:+.0f} ms); threshold {th:.4g} N")
    what = "push" if ee else "corner force"
    print(f"{'t [s]':>7} {'delta [um]':>19} {'lambda_N [N]':>17} {what + ' estimate [N]':>22} observer reference")
    t0, t1 = min(ref, got) - 0.03, max(ref, got) + 0.002
    for k in range(len(lg)):
        if t0 <= lg.t[k] <= t1:
            d, f = lg.delta[k, j0:j0 + 2], lg.lambda_N[k, j0:j0 + 2]
            on = "".join("x" if e > th else "." for e in est[k])
            lab = "".join("x" if x > 0 else "." for x in d)
            if args.disagreements and on == lab:
                continue
            print(f"{lg.t[k]:7.3f} {d[0] * 1e6:+9.2f} {d[1] * 1e6:+9.2f} {f[0]:8.3f} {f[1]:8.3f} "
                  f"{est[k, 0]:10.4f} {est[k, 1]:10.4f}       {on}       {lab}")


if __name__ == "__main__":
    main()
