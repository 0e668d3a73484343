"""Why the ``observer`` found ``first_shelf_contact`` early in ``reversed`` (seeds 7 and 12), and the fix.

    python scripts/observer_tilt.py [--seeds 7,12] [--scenario reversed]

For each seed: the demonstrations, the learned model and the RS run of the scenario (contact detector);
the observer (thresholds learned from the seed's demonstrations) runs offline over the run twice: with
the end effectors' forces on the box taken at their tips q_j (the formulation before this change) and at
the contact points p_j = q_j +- r (n - e_x) of the non-rotating spheres on the tilted sides
(:meth:`impact_lfd.detectors.MomentumObserver.contact_points`, the current one). Printed per variant: the
detected first_shelf_contact against the reference, the corner threshold, and, over the lifting samples
with both corners free (lambda_N3 = lambda_N4 = 0, from 10 ms after grasp_complete to the reference
first_shelf_contact), the largest corner-force estimate and the least-squares slope of the corner-force
couple (n_3 - n_4) / 2 against theta; beside it, the couple the tips predict from the simulator's normal
forces, r sin(theta) (lambda_N1 + lambda_N2) / (w_b cos(theta)), at the sample of that largest estimate.
A diagnostic; no committed result depends on it.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def main(argv=None) -> None:
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.detectors import MomentumObserver, learn_observer_thresholds
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import learn
    from impact_lfd.params import Params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="7,12", help="comma-separated seeds")
    ap.add_argument("--scenario", default="reversed")
    args = ap.parse_args(argv)
    params = Params()
    mp = params.model

    def tips(q):
        return q[3:5], q[5:7]

    for seed in (int(s) for s in args.seeds.split(",")):
        demos = generate_demos(params.demo.n_demos, seed, params, "mujoco", progress=False)
        model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
        lg, _ = run_execution(model, args.scenario, "rs", "mujoco", params)
        ev = lg.events
        print(f"seed {seed}, {args.scenario}: reference first_shelf_contact {ev['first_shelf_contact']:.3f} s "
              f"(first corner {lg.first_corner})")
        for label, points in (("tips q_j", tips), ("contact points p_j", None)):
            # the thresholds are learned with the same variant, as detect-eval learns them
            orig = MomentumObserver.contact_points
            if points is not None:
                MomentumObserver.contact_points = lambda self, q, f=points: f(q)
            try:
                thr = learn_observer_thresholds(demos, params)
                det = MomentumObserver(params, thresholds=thr)
                est = np.zeros((len(lg), 2))
                for k in range(len(lg)):
                    det.observe(float(lg.t[k]), lg.q[k], lg.qd[k], None, None if k == 0 else lg.u[k - 1])
                    est[k] = det.corner_force
            finally:
                MomentumObserver.contact_points = orig
            t, th = lg.t, lg.q[:, 2]
            free = ((t > ev["grasp_complete"] + 0.01) & (t < ev["first_shelf_contact"])
                    & (lg.lambda_N[:, 2] == 0) & (lg.lambda_N[:, 3] == 0))
            couple = 0.5 * (est[:, 0] - est[:, 1])
            slope = float(np.sum(couple[free] * th[free]) / np.sum(th[free] ** 2))
            k = int(np.flatnonzero(free)[np.argmax(est[free].max(axis=1))])
            pred = mp.ee_radius * math.sin(th[k]) * (lg.lambda_N[k, 0] + lg.lambda_N[k, 1]) / (mp.w_b * math.cos(th[k]))
            d = det.events["first_shelf_contact"]
            print(f"  {label:18s}: detected {d:.3f} s ({(d - ev['first_shelf_contact']) * 1e3:+.0f} ms), corner "
                  f"threshold {thr[1]:.3f} N; corners free: max estimate {est[free].max():.3f} N at t = {t[k]:.3f} s "
                  f"(theta {th[k]:+.4f} rad, tips' predicted couple {pred:.3f} N), couple/theta {slope:+.2f} N/rad")


if __name__ == "__main__":
    main()
