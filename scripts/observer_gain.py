"""Choose ``DetectorParams.observer_gain_noisy`` on held-out seeds, then score the choice on detect-eval's seeds.

    python scripts/observer_gain.py --out docs/results/observer_gain.json [--gains 200,300,...] \
        [--held-out 100..119] [--eval 0..19] [--logs DIR] [--workers 2]

With sensor noise the ``observer`` filters its momentum residual, r[n] = r[n-1] + a (f^[n] - r[n-1]) with
a = K dt / (1 + K dt): a low gain K averages the velocity noise away, and lags. For each seed the script
makes what ``detect-eval`` makes (the demonstrations, the learned model and RS in every scenario, all on
the contact detector; cached as pickles in ``--logs``, which hold this code's runs: clear the folder after
a change to the package), then, for each gain, learns the observer's noisy
thresholds from the seed's demonstrations with that gain and runs the observer offline over every log
with ``detect-eval``'s noise (the same noise seeds), scored as ``detect-eval`` scores (a detection more than
``match_window`` off is missed and false).

The gain is chosen on the held-out seeds only. First the closed loop: with each gain (at the default hold)
the noisy observer, with the fixed thresholds, drives each held-out seed's demonstrations, as
``reproduce --detector observer --sensor-noise`` does, and the gains that lose the fewest of them are
eligible (a gain that filters so much that a bounce of the grasp reads as contact switches to lifting early,
and the grasp is lost: the offline scores do not see that). Among them, the rule ``detect-eval`` picks its
best detector with: the fewest missed + false events, then the smallest mean timing error. The output has every gain's
scores on both seed sets (per event also how many detections were more than the window early or late),
the rule, the choice, the package's default (a test checks that they agree), and RS driven online by the
noisy observer on the first evaluation seed in every scenario at the first gain listed and the chosen one.

``"hold"``: where no demonstrations are at hand (``execute``, ``sweep``, ``reproduce``) the observer uses
the fixed thresholds, raised with noise by ``noise_sigmas`` standard deviations of the residual's noise; a
contact already on stays on above the fixed threshold raised by ``hold_sigmas`` only. The same scores for
each hold level (``--holds``; ``noise_sigmas`` is no hold), at the default gain, chosen by the same rule.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import pickle
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

DEFAULT_GAINS = (200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0, 1000.0, 2000.0, 5000.0)


def _seeds(text: str) -> list[int]:
    a, _, b = text.partition("..")
    return list(range(int(a), int(b) + 1)) if b else [int(s) for s in text.split(",")]


def _logs(seed: int, cache: Path):
    """The seed's demonstrations and RS runs (contact detector), from the cache or made and cached."""
    path = cache / f"seed{seed}.pkl"
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    from impact_lfd.detect_eval import seed_logs
    from impact_lfd.execution import SCENARIOS
    from impact_lfd.params import Params

    demos, rs, error = seed_logs(seed, Params(), SCENARIOS)
    if error is not None:
        raise RuntimeError(f"seed {seed}: {error}")
    d = {"demos": demos, "rs": rs}
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as f:
        pickle.dump(d, f)
    tmp.replace(path)
    return d


def seed_job(seed: int, gains: list[float], cache: str, holds: list[float] = (), closed_loop: bool = False) -> dict:
    """Worker: per gain (learned thresholds) and per hold level (the fixed thresholds, the default gain), the
    (truth, detected) event pairs of every log of one seed, with noise. With ``closed_loop`` (the held-out
    seeds), also per gain (at the default hold) and per hold level (at the default gain): how many of the
    seed's demonstrations fail when the noisy observer with the fixed thresholds drives them, as
    ``reproduce --detector observer --sensor-noise`` does (``demos_failed``)."""
    from impact_lfd.detect_eval import _events, noisy_params
    from impact_lfd.detectors import MomentumObserver, detect_offline, learn_observer_thresholds
    from impact_lfd.executors import pin_blas
    from impact_lfd.log import EVENTS
    from impact_lfd.params import Params

    pin_blas()
    d = _logs(seed, Path(cache))
    demos = d["demos"]
    logs = list(demos) + [lg for _, lg in d["rs"]]
    out = {}
    for K in gains:
        p = Params()
        p = p.replace(detector=p.detector.replace(observer_gain_noisy=K))
        thr = learn_observer_thresholds(demos, noisy_params(p, seed))
        pairs = []
        for j, lg in enumerate(logs):
            # detect-eval's noise seed for log j of this seed
            det = MomentumObserver(noisy_params(p, 1000 * seed + j), thresholds=thr)
            ev = detect_offline(det, lg)["events"]
            truth = _events(lg.events)
            pairs += [(e, truth[e], ev[e]) for e in EVENTS]
        out[str(K)] = pairs
    hold = {}
    for k in holds:
        p = Params()
        p = p.replace(detector=p.detector.replace(hold_sigmas=k))
        pairs = []
        for j, lg in enumerate(logs):
            ev = detect_offline(MomentumObserver(noisy_params(p, 1000 * seed + j)), lg)["events"]
            truth = _events(lg.events)
            pairs += [(e, truth[e], ev[e]) for e in EVENTS]
        hold[str(k)] = pairs
    row = {"seed": seed, "pairs": out, "hold": hold}
    if closed_loop:
        from impact_lfd.demos import generate_demos

        def failed(**change) -> int:
            p = Params()
            p = noisy_params(p.replace(detector=p.detector.replace(**change)), seed)
            return sum(not lg.success for lg in generate_demos(len(demos), seed, p, "mujoco", progress=False,
                                                               detector="observer"))

        row["demos_failed"] = {str(K): failed(observer_gain_noisy=K) for K in gains}
        row["hold_demos_failed"] = {str(k): failed(hold_sigmas=k) for k in holds}
    return row


def _scores(rows: list[dict], gains: list[float], window: float, tol: float, field: str = "pairs") -> dict:
    from impact_lfd.detect_eval import _score
    from impact_lfd.log import EVENTS
    from impact_lfd.params import Params

    closed = "demos_failed" if field == "pairs" else "hold_demos_failed"

    out = {}
    for K in gains:
        pairs = [p for r in rows for p in r[field][str(K)]]
        s = _score([(t, d) for _, t, d in pairs], window)
        s["beyond_tolerance"] = sum(1 for _, t, d in pairs if t is not None and (d is None or abs(d - t) > tol + 1e-9))
        s["by_event"] = {}
        for e in EVENTS:
            ep = [(t, d) for ev, t, d in pairs if ev == e]
            s["by_event"][e] = _score(ep, window)
            # which way the detections off by more than the window were off
            s["by_event"][e]["early_beyond_window"] = sum(1 for t, d in ep if None not in (t, d) and d - t < -window)
            s["by_event"][e]["late_beyond_window"] = sum(1 for t, d in ep if None not in (t, d) and d - t > window)
        failed = [r[closed][str(K)] for r in rows if closed in r]
        if failed:
            s["demos_failed"], s["demos"] = sum(failed), len(failed) * Params().demo.n_demos
        out[f"{K:g}"] = s
    return out


def choose(scores: dict) -> float:
    """The fewest demonstrations lost in the closed loop (where measured), then detect-eval's rule: the fewest
    missed + false events, then the smallest mean error."""
    def key(k):
        s = scores[k]
        return (s.get("demos_failed", 0), s["missed"] + s["false"],
                s["mean_abs_error_s"] if s["mean_abs_error_s"] is not None else math.inf)

    return float(min(scores, key=key))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--gains", default=",".join(f"{g:g}" for g in DEFAULT_GAINS))
    ap.add_argument("--holds", default="4,3,2,1,0",
                    help="hold levels (DetectorParams.hold_sigmas) to score with the fixed thresholds ('' for none)")
    ap.add_argument("--held-out", default="100..119")
    ap.add_argument("--eval", default="0..19")
    ap.add_argument("--logs", type=Path, default=None, help="cache of the seeds' logs (default: a temporary folder)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    from impact_lfd._blas import worker_init
    from impact_lfd.io import write_json
    from impact_lfd.params import Params

    gains = [float(g) for g in args.gains.split(",")]
    holds = [float(k) for k in args.holds.split(",") if k]
    held, ev = _seeds(args.held_out), _seeds(args.eval)
    if set(held) & set(ev):
        print(f"observer_gain.py: the held-out seeds {held} and the evaluation seeds {ev} overlap", file=sys.stderr)
        return 2
    dp = Params().detector
    with tempfile.TemporaryDirectory() as tmp:
        cache = args.logs or Path(tmp)
        cache.mkdir(parents=True, exist_ok=True)
        with ProcessPoolExecutor(args.workers, mp_context=mp.get_context("spawn"), initializer=worker_init) as pool:
            futs = {s: pool.submit(seed_job, s, gains, str(cache), holds, s in held) for s in held + ev}
            rows = {s: f.result() for s, f in futs.items()}
    held_scores = _scores([rows[s] for s in held], gains, dp.match_window, dp.tolerance)
    eval_scores = _scores([rows[s] for s in ev], gains, dp.match_window, dp.tolerance)
    chosen = choose(held_scores)
    hold = None
    if holds:
        hh = _scores([rows[s] for s in held], holds, dp.match_window, dp.tolerance, "hold")
        he = _scores([rows[s] for s in ev], holds, dp.match_window, dp.tolerance, "hold")
        hold = {"levels": holds, "held_out": hh, "eval": he, "chosen": choose(hh), "default": dp.hold_sigmas,
                "gain": dp.observer_gain_noisy, "noise_sigmas": dp.noise_sigmas}
    # RS driven online by the noisy observer (detect-eval's online run) at the first gain listed and the chosen one
    from impact_lfd.detect_eval import online_job
    from impact_lfd.execution import SCENARIOS

    online = {}
    for K in dict.fromkeys((gains[0], chosen)):
        p = Params()
        p = p.replace(detector=p.detector.replace(observer_gain_noisy=K))
        runs = online_job(ev[0], p.to_dict(), list(SCENARIOS), "observer")["runs"]
        online[f"{K:g}"] = {sc: {"success": r["noisy"]["success"], "failure": r["noisy"]["failure"]}
                            for sc, r in runs.items()}
    write_json(args.out, {
        "gains": gains, "noise": {"pos_std_m": dp.eval_noise_pos, "vel_std_mps": dp.eval_noise_vel},
        "match_window_s": dp.match_window, "tolerance_s": dp.tolerance,
        "rule": "on the held-out seeds: fewest demonstrations lost with the noisy observer (fixed thresholds) "
                "driving them, then fewest missed + false events, then the smallest mean abs error",
        "held_out": {"seeds": held, "scores": held_scores}, "eval": {"seeds": ev, "scores": eval_scores},
        "chosen": chosen, "default": dp.observer_gain_noisy, "online_seed": ev[0], "online_noisy": online,
        "hold": hold})
    h, e = held_scores[f"{chosen:g}"], eval_scores[f"{chosen:g}"]
    print(f"chosen observer_gain_noisy = {chosen:g} 1/s (held out: {h['missed']} missed, {h['false']} false; "
          f"evaluation: {e['missed']} missed, {e['false']} false, mean {e['mean_abs_error_s'] * 1e3:.2f} ms); "
          f"the package's default is {dp.observer_gain_noisy:g}"
          + ("" if hold is None else f"; chosen hold_sigmas = {hold['chosen']:g} (default {dp.hold_sigmas:g})")
          + f"; wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
