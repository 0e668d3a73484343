"""How far the momentum observer's force estimates are off where the true contact force is zero.

    python scripts/observer_residual.py [--seeds 0..3]

For each seed: the demonstrations and the RS runs of every scenario (contact detector), and the
``observer``'s estimates over them (t, q, qd, u only). A sample counts where the simulator's
normal force of a contact is zero at both ends of the sampling period, inside that contact's impact
phase (first contact to its end event + 30 ms, before the observer's own ``placed``): there the
estimate should be zero. Printed: percentiles of the end-effector pushes and of the corner forces
there, for the current observer and for its earlier formulation (``--before``: the damping taken at
the period's end velocity, D qd[n], and the end effectors' forces applied 1 cm inside the box, at
q_j + ee_radius n). A diagnostic for the change of the observer; no committed result depends on it.
"""

from __future__ import annotations

import argparse
import math

import numpy as np


def _before(params):
    """The observer as it was: damping D qd[n], end-effector forces at q_j +- ee_radius n_x."""
    from impact_lfd.detectors import MomentumObserver, _cross

    class Before(MomentumObserver):
        def residuals(self, q, qd, u):
            if self._prev is None or u is None:
                self._prev = (q, qd)
                return self.r_ee, self.r_box
            q0, qd0 = self._prev
            self._prev = (q, qd)
            dt, a, mp = self.dt, self.alpha, self.mp
            v, v0 = qd[3:7], qd0[3:7]
            f_ee = self.m * (v - v0) / dt - u - self.mg + self.D * v
            self.r_ee += a * (f_ee - self.r_ee)
            ab = (qd[0:3] - qd0[0:3]) / dt
            c = q[0:2]
            nx = np.array([math.cos(q[2]), math.sin(q[2])])
            p1, p2 = q[3:5] + mp.ee_radius * nx, q[5:7] - mp.ee_radius * nx
            f1, f2 = f_ee[0:2], f_ee[2:4]
            fx = mp.m_b * ab[0] + f1[0] + f2[0]
            fy = mp.m_b * ab[1] + mp.m_b * mp.g + f1[1] + f2[1]
            tau = mp.I_b * ab[2] + _cross(p1 - c, f1) + _cross(p2 - c, f2)
            self.r_box += a * (np.array([fx, fy, tau]) - self.r_box)
            return self.r_ee, self.r_box

    return Before(params, thresholds=(math.inf, math.inf))


def zero_force_estimates(logs, make) -> tuple[np.ndarray, np.ndarray]:
    ee, corner = [], []
    for lg in logs:
        det = make()
        est = np.zeros((len(lg), 4))
        for k in range(len(lg)):
            det.observe(float(lg.t[k]), lg.q[k], lg.qd[k], None, None if k == 0 else lg.u[k - 1])
            est[k, :2], est[k, 2:] = det.push, det.corner_force
        t, lam, ev = lg.t, lg.lambda_N, lg.events
        phase = [(t >= ev["first_ee_contact"]) & (t <= ev["grasp_complete"] + 0.03),
                 (t >= ev["first_shelf_contact"]) & (t <= ev["placed"] + 0.03)]
        for c in range(4):
            z = phase[c // 2][1:] & (lam[1:, c] == 0) & (lam[:-1, c] == 0)
            (ee if c < 2 else corner).append(est[1:, c][z])
    return np.concatenate(ee), np.concatenate(corner)


def main(argv=None) -> None:
    from impact_lfd.ablation import parse_seeds
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.detectors import MomentumObserver
    from impact_lfd.execution import SCENARIOS, run_execution
    from impact_lfd.learning import learn
    from impact_lfd.params import Params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0..3")
    args = ap.parse_args(argv)
    params = Params()
    logs = []
    for seed in parse_seeds(args.seeds):
        demos = generate_demos(params.demo.n_demos, seed, params, "mujoco", progress=False)
        model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
        logs += list(demos) + [run_execution(model, sc, "rs", "mujoco", params)[0] for sc in SCENARIOS]
    for label, make in (("current", lambda: MomentumObserver(params, thresholds=(math.inf, math.inf))),
                        ("before", lambda: _before(params))):
        for what, x in zip(("end-effector push", "corner force"), zero_force_estimates(logs, make), strict=True):
            p = np.percentile(x, [1, 50, 99])
            print(f"{label:8s} {what:18s} at zero force ({len(x)} samples): p1 {p[0]:+.3f} N, median {p[1]:+.3f} N, "
                  f"p99 {p[2]:+.3f} N, max |.| {np.abs(x).max():.3f} N")


if __name__ == "__main__":
    main()
