"""Command line: ``impact-lfd <command> ...`` (also ``python -m impact_lfd``).

Commands:
    validate   cross-validate MuJoCo against the ODE model (eq. 4-2)
    demos      generate noisy demonstrations (section 4-4, Appendix C)
    learn      segment, extend and fit one ProMP per mode (chapter 3)
    execute    run one execution with the RS or a classical controller
    reproduce  the whole pipeline: demos, learning, executions, report, videos
    bench      time a control step against its floor (mj_step + the bare QP solve)
    ablate     success and cost of each departure from the thesis over seeds
    sweep      robustness maps: success and peaking over a perturbation space, on local processes or Dask

Bad input prints one line ``impact-lfd: error: ...`` and exits with code 2;
a numerical failure exits with code 1 after saving what was produced.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from impact_lfd.errors import ImpactLfdError, InputError
from impact_lfd.registry import CONTROLLERS, PLANTS, SCENARIOS, SPACES

EXIT_INPUT = 2
EXIT_FAILURE = 1


class _Parser(argparse.ArgumentParser):
    """argparse that reports bad input as one line (no usage dump)."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError(f"{message} (see '{self.prog} --help')")


def _int_at_least(minimum: int, what: str):
    """argparse type: an integer >= ``minimum``, with a one-line message naming ``what``."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = None
        if v is None or v < minimum:
            raise argparse.ArgumentTypeError(f"{what} must be an integer >= {minimum}, got {text!r}")
        return v

    return parse


_seed = _int_at_least(0, "seed (a non-negative integer)")
_positive_int = _int_at_least(1, "count (a positive integer)")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return v


def _sweep_help() -> str:
    from impact_lfd import perturbations

    lines = ["Robustness maps: every perturbation of --space is run with every controller.", "",
             "Perturbation spaces:"]
    lines += [f"  {n:<12s} {SPACES.entry(n).description}" for n in SPACES.names()]
    lines += ["  FILE.toml    [variables] knob = [low, high] (uniform), [fixed] knob = value, optional edges",
              "", "Knobs:"]
    lines += [f"  {k.name:<17s} [{k.unit}] {k.doc}" for k in perturbations.KNOBS.values()]
    return "\n".join(lines)


def _params(variant: str):
    from impact_lfd.params import Params

    return Params() if variant == "stabilized" else Params.as_written()


def _add_variant(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", choices=("stabilized", "as_written"), default="stabilized",
                   help="physics variant: the thesis model as written, or with the documented "
                        "departures that make the closed loop settle (default; see README)")


def _add_plant(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=PLANTS.names(), default="mujoco",
                   help="physics (default mujoco): " + ", ".join(PLANTS.names()))


def _solver(text: str) -> str:
    from impact_lfd.control.solvers import solver_names

    if text not in solver_names():
        raise argparse.ArgumentTypeError(f"unknown QP solver {text!r}; valid solvers: {', '.join(solver_names())}")
    return text


def _add_solver(p: argparse.ArgumentParser) -> None:
    p.add_argument("--solver", type=_solver, default="piqp",
                   help="QP solver: piqp (default), daqp, or qpsolvers:NAME for any installed qpsolvers backend")


def _add_ref_acceleration(p: argparse.ArgumentParser) -> None:
    from impact_lfd.params import REF_ACCELERATIONS

    p.add_argument("--ref-acceleration", choices=REF_ACCELERATIONS, default="zero",
                   help="reference acceleration of the tracking law (3-18) on learned references: zero "
                        "(default, the thesis's 4-30) or promp (the ProMP mean's analytic second derivative)")


def _with_ref_acceleration(params, args):
    return params.replace(controller=params.controller.replace(ref_acceleration=args.ref_acceleration))


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="impact-lfd", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("validate", help="cross-validate MuJoCo against the ODE model")
    p.add_argument("--out", default="validate_out", help="output directory (default: validate_out)")
    p.add_argument("--cases", nargs="+", default=None, help="subset of cases to run")
    p.add_argument("--force", action="store_true", help="overwrite a previous validation in --out")
    _add_variant(p)

    p = sub.add_parser("demos", help="generate noisy demonstrations")
    p.add_argument("--n", type=_positive_int, default=5, help="number of demonstrations (default 5)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, a non-negative integer")
    _add_plant(p)
    _add_solver(p)
    p.add_argument("--out", default="demos.npz", help="output .npz (a .json summary is written beside it)")
    _add_variant(p)

    p = sub.add_parser("learn", help="fit the per-mode ProMPs on a demonstrations file")
    p.add_argument("demos", help="demonstrations .npz written by 'impact-lfd demos'")
    p.add_argument("--out", default="model.npz", help="output model .npz (a .json beside it)")
    p.add_argument("--figures", default=None, help="directory for the learning figures (optional)")

    p = sub.add_parser("execute", help="run one execution of a learned model")
    p.add_argument("model", help="learned model .npz written by 'impact-lfd learn'")
    p.add_argument("--scenario", default="nominal", choices=SCENARIOS.names(),
                   help="scenario (default nominal): " + ", ".join(SCENARIOS.names()))
    p.add_argument("--controller", choices=CONTROLLERS.names(), default="rs",
                   help="controller (default rs): " + ", ".join(CONTROLLERS.names()))
    _add_plant(p)
    _add_solver(p)
    _add_ref_acceleration(p)
    p.add_argument("--out", default="run.npz", help="output .npz log (metrics in a .json beside it)")

    p = sub.add_parser("reproduce", help="run the whole pipeline and write a report")
    p.add_argument("--out", default="reproduce_out", help="output directory (default: reproduce_out)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--no-video", action="store_true", help="skip rendering the MP4 videos")
    p.add_argument("--force", action="store_true", help="overwrite a previous run in --out")
    _add_variant(p)
    _add_ref_acceleration(p)

    p = sub.add_parser("ablate", help="success and cost of each departure from the thesis, over seeds")
    p.add_argument("--seeds", required=True, help="seed range A..B (inclusive), e.g. 0..19")
    p.add_argument("--out", required=True, help="output directory (ablation.json; rerunning resumes)")
    p.add_argument("--departures", default=None,
                   help="comma-separated subset of: ee_damping, corner_damping, baumgarte_kd, extension_instants")
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")

    p = sub.add_parser("sweep", help="success and peaking of the controllers over a perturbation space "
                                     "(local processes or a Dask cluster; rerunning resumes)",
                       description=_sweep_help(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="learned model .npz written by 'impact-lfd learn'")
    p.add_argument("--runs", type=_positive_int, required=True,
                   help="number of perturbations (each is run with every controller)")
    p.add_argument("--seed", type=_seed, default=0, help="seed of the sampling (default 0)")
    p.add_argument("--out", required=True, help="output directory (runs.jsonl, sweep.json, figures; rerunning "
                                                "resumes)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local worker processes (default: every core)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the jobs on the dask.distributed scheduler at ADDRESS (tcp://HOST:PORT; "
                        "pip install -e '.[cluster]')")
    p.add_argument("--dask-timeout", type=_positive_float, default=10.0, metavar="S",
                   help="seconds to wait for the scheduler (default 10)")
    p.add_argument("--controllers", default="rs,classical,classical_interim",
                   help="comma-separated controllers (default rs,classical,classical_interim): "
                        + ", ".join(CONTROLLERS.names()))
    p.add_argument("--space", default="default", metavar="NAME|FILE.toml",
                   help="perturbation space (default 'default'): " + ", ".join(SPACES.names())
                        + ", or a TOML file")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")

    p = sub.add_parser("bench", help="time a control step against its floor (mj_step + bare QP solve)")
    p.add_argument("--out", default="bench.json", help="output JSON (default bench.json)")
    p.add_argument("--quick", action="store_true", help="fewer repeats, no reproduce timing")
    _add_solver(p)
    return ap


# --------------------------------------------------------------------------


def cmd_validate(args) -> int:
    from impact_lfd.io import check_output_dir
    from impact_lfd.validate import CASES, check_tolerances, write_validation

    cases = tuple(args.cases) if args.cases else CASES
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise InputError(f"unknown case(s) {bad}; valid cases: {', '.join(CASES)}")
    out = check_output_dir(args.out, force=args.force, marker="validate.json")
    params = _params(args.variant)
    t0 = time.perf_counter()
    results = write_validation(out, params, cases=cases,
                               progress=lambda s: print(f"  validate: {s}", file=sys.stderr, flush=True))
    ok = check_tolerances(results)
    for case, checks in ok.items():
        line = ", ".join(f"{k} {'ok' if v else 'OUT OF TOLERANCE'}" for k, v in checks.items())
        print(f"{case}: {line}")
    print(f"wrote {out / 'validate.json'} ({time.perf_counter() - t0:.1f} s)")
    failed = [f"{case}.{k}" for case, checks in ok.items() for k, v in checks.items() if not v]
    if failed:
        print(f"impact-lfd: {len(failed)} check(s) out of tolerance: {', '.join(failed)}", file=sys.stderr)
        return EXIT_FAILURE
    return 0


def cmd_demos(args) -> int:
    from impact_lfd.demos import demo_line, demo_statistics, generate_demos, save_demos
    from impact_lfd.io import check_output_file

    out = check_output_file(args.out, suffix=".npz")
    params = _params(args.variant)
    t0 = time.perf_counter()
    params = params.replace(controller=params.controller.replace(qp_solver=args.solver))
    logs = generate_demos(args.n, args.seed, params, args.plant,
                          on_demo=lambda d, lg: print(demo_line(d, lg), flush=True))
    npz, js = save_demos(out, logs, params, args.seed, args.plant)
    st = demo_statistics(logs)
    print(f"{st['n_success']}/{st['n']} succeeded; first_ee {st['first_ee']}, first_corner "
          f"{st['first_corner']}, first_ee_contact spread {st['first_ee_contact_spread_s'] * 1e3:.1f} ms; "
          f"wrote {npz} and {js} ({time.perf_counter() - t0:.1f} s)")
    if st["n_success"] < st["n"]:
        print(f"impact-lfd: {st['n'] - st['n_success']} demonstration(s) failed; they are kept in "
              f"{npz} and marked failed", file=sys.stderr)
        return EXIT_FAILURE
    return 0


def cmd_learn(args) -> int:
    from impact_lfd.learning import learn_command

    learn_command(args.demos, args.out)
    if args.figures:
        from impact_lfd.learning import load_model
        from impact_lfd.log import load_rollouts
        from impact_lfd.plots_learning import plot_all

        out = Path(args.figures)
        out.mkdir(parents=True, exist_ok=True)
        paths = plot_all(load_model(args.out), load_rollouts(args.demos)[0], out)
        print(f"wrote {len(paths)} figures to {out}")
    return 0


def cmd_execute(args) -> int:
    from impact_lfd.execution import run_execution
    from impact_lfd.io import check_output_file, write_json
    from impact_lfd.learning import load_model
    from impact_lfd.log import save_rollouts

    out = check_output_file(args.out, suffix=".npz")
    model = load_model(args.model)
    t0 = time.perf_counter()
    from impact_lfd.params import Params

    params = _with_ref_acceleration(Params.from_dict(model.params) if model.params else Params(), args)
    log, m = run_execution(model, args.scenario, args.controller, args.plant, params, solver=args.solver)
    js = out.with_suffix(".json")
    save_rollouts(out, [log], kind="execution",
                  header={"model": str(args.model), "scenario": args.scenario, "controller": args.controller,
                          "plant": args.plant, "params": model.params})
    write_json(js, m)
    ev = " ".join(f"{k}={v:.3f}" if v is not None else f"{k}=--" for k, v in m["events"].items())
    pk = m["peak_error_near_impacts"]
    print(f"{args.scenario} / {args.controller} / {args.plant}: {'ok' if m['success'] else 'FAIL'} {ev}")
    if not m["success"]:
        print(f"  failure: {m['failure']}")
    print(f"  first_ee={m['first_ee']} first_corner={m['first_corner']} placement error "
          f"{m['placement_error_m'] * 1e3:.2f} mm; peak error near impacts: position "
          f"{_fmt(pk['position'], 1e3)} mm, velocity {_fmt(pk['velocity'])} m/s; peak input "
          f"{_fmt(m['peak_input_near_impacts_N'])} N")
    print(f"wrote {out} and {js} ({time.perf_counter() - t0:.1f} s)")
    return 0 if m["success"] else EXIT_FAILURE


def _fmt(x, scale: float = 1.0) -> str:
    return "--" if x is None else f"{x * scale:.3g}"


def cmd_reproduce(args) -> int:
    from impact_lfd.pipeline import baseline_failed, peak_velocity_ratios, reproduce

    s = reproduce(args.out, seed=args.seed, params=_with_ref_acceleration(_params(args.variant), args),
                  video=not args.no_video,
                  force=args.force, progress=True)
    ok = {sc: {c: bool(m.get("success")) for c, m in d.items()} for sc, d in s.get("executions", {}).items()}
    for sc, d in ok.items():
        print(f"{sc:>20s}: " + ", ".join(f"{c} {'ok' if v else 'FAIL'}" for c, v in d.items()))
    for b in [c for c in CONTROLLERS.names() if c != "rs"]:
        rat, failed = peak_velocity_ratios(s, b), baseline_failed(s, b)
        print(f"peak velocity error near impacts, RS / {b}: "
              + ", ".join(f"{sc} {_fmt(r)}{' (baseline failed)' if failed.get(sc) else ''}"
                          for sc, r in rat.items()))
    print(f"wrote {Path(args.out) / 'summary.json'} and {Path(args.out) / 'report.md'} "
          f"({s['wall_time_s']['total']:.1f} s)")
    if s.get("stages_failed"):
        print(f"impact-lfd: stage(s) failed: {', '.join(s['stages_failed'])}; see summary.json",
              file=sys.stderr)
        return EXIT_FAILURE
    return 0


def cmd_ablate(args) -> int:
    from impact_lfd.ablation import ablate, check_departures, parse_seeds

    seeds = parse_seeds(args.seeds)
    names = check_departures(args.departures.split(",") if args.departures else None)
    res = ablate(args.out, seeds, names, workers=args.workers)
    for name, d in res["departures"].items():
        line = ", ".join(f"{v}: demos {_fmt(d['demo_success'][str(v)])}, RS {_fmt(d['rs_success'][str(v)])}"
                         for v in d["values"])
        print(f"{name} [{d['unit']}] (default {d['chosen']}): {line}")
    print(f"wrote {Path(args.out) / 'ablation.json'}")
    return 0


def cmd_sweep(args) -> int:
    from impact_lfd.sweep import sweep

    out = Path(args.out)
    s = sweep(args.model, args.runs, args.seed, out, space=args.space, controllers=args.controllers,
              workers=args.workers, dask=args.dask, dask_timeout=args.dask_timeout, figures=not args.no_figures)
    for c, d in s["controllers"].items():
        ci = d["ci95"]
        print(f"{c:>18s}: {d['runs']} runs, success {_fmt(d['success_rate'])}"
              + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else ""))
    rpm = s["runs_per_min"]
    rate = "–" if rpm is None else f"{rpm:.1f}"
    print(f"{rate} runs/min on {s['workers']} worker(s) ({s['executor']}); wrote "
          f"{out / 'runs.jsonl'}, {out / 'sweep.json'} and {out / 'analysis.json'}")
    return 0


def cmd_bench(args) -> int:
    from impact_lfd.bench import bench
    from impact_lfd.io import check_output_file, write_json

    out = check_output_file(args.out, suffix=".json")
    res = bench(solver=args.solver, quick=args.quick, progress=lambda s: print(f"  bench: {s}", file=sys.stderr))
    write_json(out, res)
    for k, v in res["step_us"].items():
        print(f"{k:>12s} step {v['median']:6.1f} us (floor {res['floor_us'][k]:6.1f} us, "
              f"{res['step_over_floor'][k]:.2f}x): " + ", ".join(f"{p} {v[p]:.1f}" for p in
                                                               ("physics", "readout", "reference", "qp_build",
                                                                "qp_solve", "other") if p in v))
    print(f"RS rollout {res['rollout_s']['mujoco']:.3f} s on MuJoCo ({res['realtime_factor_mujoco']:.1f}x real "
          f"time), {res['rollout_s']['ode']:.2f} s on the ODE plant; learn {res['learn_s']:.2f} s; "
          f"2 workers {res['workers']['speedup_2_over_1']:.2f}x one; wrote {out}")
    return 0


COMMANDS = {"validate": cmd_validate, "demos": cmd_demos, "learn": cmd_learn, "execute": cmd_execute,
            "reproduce": cmd_reproduce, "bench": cmd_bench,
            "ablate": cmd_ablate, "sweep": cmd_sweep}


def main(argv: Sequence[str] | None = None) -> int:
    from impact_lfd import _blas

    # one BLAS thread per process: the environment before numpy is first imported (the console
    # entry imports nothing that imports numpy before this), threadpoolctl where it already is
    _blas.pin_env()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        with _blas.limited():
            return COMMANDS[args.command](args)
    except InputError as e:
        print(f"impact-lfd: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except ImpactLfdError as e:
        print(f"impact-lfd: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        print("impact-lfd: interrupted", file=sys.stderr)
        return 130
