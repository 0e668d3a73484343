"""What each correction of the momentum observer's estimates does, one at a time.

    python scripts/observer_estimator.py --out docs/results/observer_estimator.json [--seeds 0..19]

For each seed: the demonstrations and the RS runs of every scenario on the ``contact`` detector (the
reference runs of ``detect-eval``, :func:`impact_lfd.detect_eval.seed_logs`). Over them, the observer
without noise in five formulations, each adding one correction to the one before:

* ``before``: the observer before these corrections (commit 8a097da) -- gain 1e6 1/s (the one-step
  residual keeps 1/1001 of the period before), the moment arms at the period's end pose, the support
  split with the friction taken at the corners' mean height, and the forces at the end effector's
  deepest point and at the corner itself (``observer_contact_depth`` = 1, the thesis's (4-1));
* ``one_step``: gain 1e12 1/s (the default ``observer_gain``): the period's mean force, no leak;
* ``friction_split``: each corner's friction in proportion to its normal force
  (:meth:`~impact_lfd.detectors.MomentumObserver.split_support`);
* ``overlap_middle``: the forces at the middle of the overlap (``observer_contact_depth`` = 0.5,
  MuJoCo's contact point);
* ``mean_pose`` (the current observer): the moment arms at the period's mean pose.

Per formulation: the estimates where the simulator's force is zero -- an end effector's push and a
corner's force in its impact phase (first contact to its end event + 30 ms) where that contact's normal
force is zero at the period's two ends and at the sample before (so that the period holds no contact), and
a corner's force while the box is in the air over the shelf (both corners' forces zero so), and the events:
thresholds learned from each seed's demonstrations as ``detect-eval`` learns them (``observer_learn``
``events``), the observer's rules run offline over every run (the corner rules from its own
``grasp_complete``), scored against the contact-derived events as ``detect-eval`` scores them (a detection
more than ``match_window`` off is missed and false). The last formulation's scores are ``detect-eval``'s
(``docs/results/detect.json``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from impact_lfd.detectors import MomentumObserver

#: the formulations, in the order their corrections were added, and what each one changes
VARIANTS = ("before", "one_step", "friction_split", "overlap_middle", "mean_pose")
CHANGES = {
    "before": "the observer before these corrections (gain 1e6 1/s, friction at the corners' mean height, forces "
              "at the deepest point, arms at the end pose)",
    "one_step": "gain 1e12 1/s: the period's mean force, nothing of the period before",
    "friction_split": "each corner's friction in proportion to its normal force",
    "overlap_middle": "the forces at the middle of the overlap (MuJoCo's contact point)",
    "mean_pose": "the moment arms at the period's mean pose (the current observer)",
}


class _EndPose(MomentumObserver):
    """The moment arms at the period's end pose (before ``mean_pose``)."""

    def moment_pose(self, q0, q):
        return q


class _MeanHeightSplit(_EndPose):
    """Also the support split with the friction's moment at the corners' mean height (before
    ``friction_split``)."""

    def split_support(self, q, wrench):
        pts = self.support_points(q)
        rx, ry = pts[:, 0] - q[0], float(pts[:, 1].mean() - q[1])
        fx, fy, tau = (float(x) for x in wrench)
        span = rx[1] - rx[0]
        n4 = (tau + ry * fx - rx[0] * fy) / span if abs(span) > 1e-9 else fy / 2
        return np.array([fy - n4, n4])


def variant(name: str, params):
    """(observer class, params) of one formulation."""
    d = params.detector
    if name == "before":
        return _MeanHeightSplit, params.replace(detector=d.replace(observer_gain=1e6, observer_contact_depth=1.0))
    if name == "one_step":
        return _MeanHeightSplit, params.replace(detector=d.replace(observer_contact_depth=1.0))
    if name == "friction_split":
        return _EndPose, params.replace(detector=d.replace(observer_contact_depth=1.0))
    if name == "overlap_middle":
        return _EndPose, params
    if name == "mean_pose":
        return MomentumObserver, params
    raise KeyError(f"unknown formulation {name!r}; use one of {', '.join(VARIANTS)}")


def zero_force(runs) -> dict[str, list[float]]:
    """The estimates where the simulator's normal force is zero over the period (see the module's text)."""
    ee, corner, flight = [], [], []
    for t, push, cf, over, lg in runs:
        lam, ev = lg.lambda_N, lg.events
        open_ = np.zeros_like(lam, dtype=bool)
        open_[2:] = (lam[2:] == 0) & (lam[1:-1] == 0) & (lam[:-2] == 0)
        phase = [(t >= ev["first_ee_contact"]) & (t <= ev["grasp_complete"] + 0.03),
                 (t >= ev["first_shelf_contact"]) & (t <= ev["placed"] + 0.03)]
        for c in range(4):
            z = phase[c // 2] & open_[:, c]
            (ee if c < 2 else corner).append((push[:, c] if c < 2 else cf[:, c - 2])[z])
        air = phase[1] & open_[:, 2] & open_[:, 3] & over.all(axis=1)
        flight.append(cf[air].ravel())
    return {k: np.concatenate(v) for k, v in (("ee", ee), ("corner", corner), ("corner_in_air", flight))}


def score_runs(runs, thresholds, params) -> list[dict]:
    """Per run and event: (truth, detected) with the observer's rules on its estimates (corner rules from its
    own grasp_complete, as its state machine starts them)."""
    from impact_lfd.detectors import observer_rule_events
    from impact_lfd.log import EVENTS

    dim = float(params.controller.delta_im)
    out = []
    for t, push, cf, over, lg in runs:
        got = observer_rule_events(t, push, cf, over, thresholds, dim)
        out += [{"event": e, "truth": float(lg.events[e]), "detected": d} for e, d in zip(EVENTS, got, strict=True)]
    return out


def seed_job(seed: int, params_dict: dict) -> dict:
    from impact_lfd.detect_eval import seed_logs
    from impact_lfd.detectors import learn_observer_thresholds, observer_estimates
    from impact_lfd.execution import SCENARIOS
    from impact_lfd.params import Params

    params = Params.from_dict(params_dict)
    demos, rs, error = seed_logs(seed, params, list(SCENARIOS))
    logs = list(demos) + [lg for _, lg in rs]
    row: dict = {"seed": seed, "error": error, "variants": {}}
    for name in VARIANTS:
        cls, p = variant(name, params)
        thr = learn_observer_thresholds(demos, p, observer=cls)
        runs, _ = observer_estimates(cls(p, thresholds=(math.inf, math.inf)), logs, p)
        z = zero_force(runs)
        row["variants"][name] = {"thresholds": list(thr), "pairs": score_runs(runs, thr, p),
                                 "zero_force": {k: np.abs(v).tolist() for k, v in z.items()}}
    return row


def summarize(rows: list[dict], params) -> dict:
    w, tol = float(params.detector.match_window), float(params.detector.tolerance)
    out: dict = {"seeds": [r["seed"] for r in rows], "errors": [f"seed {r['seed']}: {r['error']}" for r in rows
                                                                if r["error"]],
                 "match_window_s": w, "tolerance_s": tol, "variants": {}}
    from impact_lfd.detect_eval import _score

    for name in VARIANTS:
        pairs = [p for r in rows for p in r["variants"][name]["pairs"]]
        sc = _score([(p["truth"], p["detected"]) for p in pairs], w)
        within = sum(p["detected"] is not None and abs(p["detected"] - p["truth"]) <= tol + 1e-9 for p in pairs)
        z = {k: np.concatenate([np.asarray(r["variants"][name]["zero_force"][k]) for r in rows])
             for k in ("ee", "corner", "corner_in_air")}
        thr = np.array([r["variants"][name]["thresholds"] for r in rows])
        out["variants"][name] = {
            "change": CHANGES[name], **sc, "beyond_tolerance": sc["events"] - within,
            "by_event_beyond": {e: sum(p["event"] == e and (p["detected"] is None
                                                            or abs(p["detected"] - p["truth"]) > tol + 1e-9)
                                       for p in pairs) for e in dict.fromkeys(p["event"] for p in pairs)},
            "zero_force_N": {k: {"samples": int(v.size), "p99": float(np.percentile(v, 99)), "max": float(v.max())}
                             for k, v in z.items()},
            "thresholds_N": {"ee": [float(thr[:, 0].min()), float(thr[:, 0].max())],
                             "corner": [float(thr[:, 1].min()), float(thr[:, 1].max())]}}
    return out


def main(argv=None) -> int:
    from tqdm import tqdm

    from impact_lfd.ablation import parse_seeds
    from impact_lfd.errors import InputError
    from impact_lfd.io import write_json
    from impact_lfd.params import Params
    from impact_lfd.pipeline import make_pool

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0..19")
    ap.add_argument("--out", required=True, help="the JSON to write")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
    except InputError as e:
        print(f"observer_estimator.py: {e}", file=sys.stderr)
        return 2
    params = Params()
    rows = []
    with make_pool(args.workers) as pool:
        futs = [pool.submit(seed_job, s, params.to_dict()) for s in seeds]
        for f in tqdm(futs, desc="seeds", unit="seed"):
            rows.append(f.result())
    res = summarize(sorted(rows, key=lambda r: r["seed"]), params)
    write_json(args.out, res)
    for name, v in res["variants"].items():
        print(f"{name:15s} beyond {v['beyond_tolerance']:3d}  max {v['max_abs_error_s'] * 1e3:5.1f} ms  "
              f"mean {v['mean_abs_error_s'] * 1e3:.2f} ms  corner in the air max "
              f"{v['zero_force_N']['corner_in_air']['max']:.4f} N")
    print(f"wrote {Path(args.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
