"""Command line: ``impact-lfd <command> ...`` (also ``python -m impact_lfd``).

Commands:
    validate   cross-validate MuJoCo against the ODE model (eq. 4-2)
    demos      generate noisy demonstrations (section 4-4, Appendix C)
    learn      segment, extend and fit one ProMP per mode (chapter 3)
    execute    run one execution with the RS or a classical controller
    reproduce  the whole pipeline: demos, learning, executions, report, videos
    bench      time a control step against its floor (mj_step + the bare QP solve)
    ablate     success and cost of each departure from the thesis over seeds
    detect-eval  kinematic impact detectors against the contact-derived events, over seeds
    export-demos / import-demos   demonstrations as long-format CSV (your own data)
    view / export-model   replay a run in MuJoCo's viewer; write the compiled MJCF of the parameters
    sweep      robustness maps: success and peaking over a perturbation space, on local processes or Dask

Every command that runs the model takes ``--params FILE.toml`` and
``--set section.key=value`` (repeatable; see :mod:`impact_lfd.config`) and writes
the effective parameters and what produced them to ``config.toml`` beside its output.

Exit codes: 0 success; 1 a run that failed its task (a failed demonstration,
an execution that did not place the box, a validation out of tolerance, a
failed pipeline stage, a sweep whose worker process died); 2 a usage or input error (one line
``impact-lfd: error: ...``); 3 a numerical failure (an infeasible QP, a
diverging simulation, a missing event, a failed fit), after saving what was
produced. ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from impact_lfd.errors import DataFileError, ImpactLfdError, InputError, ParameterError, RenderUnavailable
from impact_lfd.registry import CONTROLLERS, DETECTORS, PLANTS, SCENARIOS, SPACES

EXIT_FAILURE = 1
EXIT_INPUT = 2
EXIT_NUMERICAL = 3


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
    lines += ["  FILE.toml    [variables] knob = [low, high] (uniform), [fixed] knob = value, optional edges, "
              "optional task = \"dual_panda\"", "", "Knobs:"]
    lines += [f"  {k.name:<17s} [{k.unit}] {k.doc}" for k in perturbations.KNOBS.values()]
    lines += ["", "Knobs of --task dual_panda:"]
    lines += [f"  {k.name:<17s} [{k.unit}] {k.doc}" for k in perturbations.knobs_of("dual_panda").values()]
    return "\n".join(lines)


def _params(variant: str, args=None):
    """The variant's parameters, then ``--params`` and ``--set`` of ``args`` (when given)."""
    from impact_lfd.params import Params

    p = Params() if variant == "stabilized" else Params.as_written()
    return _overridden(p, args)


def _overridden(base, args):
    from impact_lfd.config import resolve_params

    if args is None:
        return base
    return resolve_params(base, getattr(args, "params", None), getattr(args, "set", None))


def _add_params(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", default=None, metavar="FILE.toml",
                   help="parameter file: TOML tables [model], [departures], [sim], [controller], [promp], "
                        "[demo] (a config.toml of an earlier output works too)")
    p.add_argument("--set", action="append", default=None, metavar="SECTION.KEY=VALUE",
                   help="override one parameter after --params, e.g. --set controller.kp=400 (repeatable)")


def _add_variant(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variant", choices=("stabilized", "as_written"), default="stabilized",
                   help="physics variant: the thesis model as written, or with the documented "
                        "departures that make the closed loop settle (default; see README)")


def _add_plant(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plant", choices=PLANTS.names(), default="mujoco",
                   help="physics (default mujoco): " + ", ".join(PLANTS.names()))


def _offset(what: str):
    """argparse type: a finite offset in metres, with a one-line message naming ``what``."""
    import math

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{what} must be a finite number of metres, got {text!r}")
        return v

    return parse


def _solver(text: str) -> str:
    from impact_lfd.control.solvers import solver_names

    if text not in solver_names():
        raise argparse.ArgumentTypeError(f"unknown QP solver {text!r}; valid solvers: {', '.join(solver_names())}")
    return text


def _add_solver(p: argparse.ArgumentParser) -> None:
    p.add_argument("--solver", type=_solver, default=None,
                   help="QP solver: piqp (the default controller.qp_solver), daqp, or qpsolvers:NAME for any "
                        "installed qpsolvers backend")


def _add_ref_acceleration(p: argparse.ArgumentParser) -> None:
    from impact_lfd.params import REF_ACCELERATIONS

    p.add_argument("--ref-acceleration", choices=REF_ACCELERATIONS, default=None,
                   help="reference acceleration of the tracking law (3-18) on learned references: zero "
                        "(the default controller.ref_acceleration, the thesis's 4-30) or promp (the ProMP "
                        "mean's analytic second derivative)")


def _with_ref_acceleration(params, args):
    """``--ref-acceleration``, where given, over the parameter file and ``--set``."""
    if getattr(args, "ref_acceleration", None) is None:
        return params
    return params.replace(controller=params.controller.replace(ref_acceleration=args.ref_acceleration))


def _params_of(model):
    """The parameters a learned model was made with (the defaults for a model that holds none)."""
    from impact_lfd.params import Params

    return Params.from_dict(model.params) if model.params else Params()


def _config(where, params) -> None:
    """``config.toml`` beside (a file) or inside (a folder) an output: the parameters and their provenance."""
    from impact_lfd.config import write_config

    write_config(where, params)


def _add_detector(p: argparse.ArgumentParser) -> None:
    p.add_argument("--detector", choices=DETECTORS.names(), default="contact",
                   help="impact detector driving the mode switches (default contact): " + ", ".join(DETECTORS.names()))
    p.add_argument("--sensor-noise", default=None, metavar="POS,VEL",
                   help="std of the noise on every measured position [m] and velocity [m/s] a kinematic detector "
                        "sees, e.g. 1e-4,1e-3 (seeded; default none)")


def _add_cache(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cache", default=None, metavar="DIR",
                   help="cache of the demonstrations and learned models, by content hash (default "
                        "$IMPACT_LFD_CACHE, else ~/.cache/impact-lfd)")
    p.add_argument("--no-cache", action="store_true", help="generate and learn afresh; read and write no cache")


def _cache(args):
    """``--cache DIR`` / ``--no-cache`` as :func:`impact_lfd.cache.open_cache` takes it."""
    if args.no_cache and args.cache:
        raise InputError("--cache DIR and --no-cache exclude each other; give one")
    return None if args.no_cache else (args.cache or "default")


def _with_detector(params, args):
    """``params`` with ``--sensor-noise`` applied (InputError for a bad value or the contact detector)."""
    noise = _sensor_noise(args)
    if noise is None:
        return params
    pos, vel = noise
    return params.replace(detector=params.detector.replace(sensor_noise_pos=pos, sensor_noise_vel=vel))


def _sensor_noise(args) -> tuple[float, float] | None:
    """``--sensor-noise POS,VEL`` as two stds (None when not given); InputError for a bad value or the contact
    detector."""
    if args.sensor_noise is None:
        return None
    if args.detector == "contact":
        raise InputError("--sensor-noise applies to the kinematic detectors only (the contact detector reads "
                         f"the simulator's indentations); pick --detector {' or '.join(DETECTORS.names('kinematic'))}")
    try:
        pos, vel = (float(x) for x in args.sensor_noise.split(","))
    except ValueError:
        raise InputError(f"--sensor-noise {args.sensor_noise!r}: give POS,VEL, two non-negative stds in m and "
                         "m/s, e.g. 1e-4,1e-3") from None
    import math

    if not (math.isfinite(pos) and math.isfinite(vel) and pos >= 0 and vel >= 0):
        raise InputError(f"--sensor-noise {args.sensor_noise!r}: the stds must be finite and >= 0")
    return pos, vel


def _departures(task: str) -> list[str]:
    from impact_lfd.ablation import ablation_task

    return list(ablation_task(task).departures)


def _dual_scenarios() -> list[str]:
    """The scenario names ``execute --task dual_panda`` takes (:data:`impact_lfd.dual_panda.commands.CLI_SCENARIOS`)."""
    from impact_lfd.dual_panda.commands import CLI_SCENARIOS

    return list(CLI_SCENARIOS)


def _task_scenarios(task: str) -> list[str]:
    """``execute --scenario``'s choices: the planar scenarios, or with ``--task dual_panda`` that task's."""
    return _dual_scenarios() if task == "dual_panda" else SCENARIOS.names()


def _task_of(argv: Sequence[str]) -> str:
    """The ``--task`` of a command line (planar when not given): the choices of some options depend on it."""
    for i, a in enumerate(argv):
        if a == "--task" and i + 1 < len(argv):
            return argv[i + 1]
        if a.startswith("--task="):
            return a.split("=", 1)[1]
    return "planar"


def build_parser(task: str = "planar") -> argparse.ArgumentParser:
    """The parser; ``task`` (the line's ``--task``, :func:`_task_of`) sets the choices of ``execute --scenario``."""
    from impact_lfd import __version__

    ap = _Parser(prog="impact-lfd", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"impact-lfd {__version__}")
    ap.add_argument("--debug", action="store_true", help="show the Python traceback of an error")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("validate", help="cross-validate MuJoCo against the ODE model")
    p.add_argument("--out", default="validate_out", help="output directory (default: validate_out)")
    p.add_argument("--cases", nargs="+", default=None, help="subset of cases to run")
    p.add_argument("--force", action="store_true", help="overwrite a previous validation in --out")
    _add_variant(p)
    _add_params(p)

    p = sub.add_parser("demos", help="generate noisy demonstrations")
    p.add_argument("--n", type=_positive_int, default=5, help="number of demonstrations (default 5)")
    p.add_argument("--seed", type=_seed, default=0, help="random seed, a non-negative integer")
    _add_plant(p)
    _add_solver(p)
    p.add_argument("--out", default="demos.npz", help="output .npz (a .json summary is written beside it)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_variant(p)
    _add_params(p)
    _add_detector(p)

    p = sub.add_parser("learn", help="fit the per-mode ProMPs on a demonstrations file")
    p.add_argument("demos", help="demonstrations .npz written by 'impact-lfd demos'")
    p.add_argument("--out", default="model.npz", help="output model .npz (a .json beside it)")
    p.add_argument("--figures", default=None, help="directory for the learning figures (optional)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_params(p)

    p = sub.add_parser("execute", help="run one execution of a learned model")
    p.add_argument("model", help="learned model .npz written by 'impact-lfd learn'")
    p.add_argument("--scenario", default="nominal", choices=_task_scenarios(task),
                   help="scenario (default nominal): " + ", ".join(SCENARIOS.names()) + "; with --task "
                        "dual_panda: " + ", ".join(_dual_scenarios()))
    p.add_argument("--controller", choices=CONTROLLERS.names(), default="rs",
                   help="controller (default rs): " + ", ".join(CONTROLLERS.names()))
    _add_plant(p)
    _add_solver(p)
    _add_ref_acceleration(p)
    p.add_argument("--out", default="run.npz", help="output .npz log (metrics in a .json beside it)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_params(p)
    _add_detector(p)
    p.add_argument("--box-x-offset", type=_offset("--box-x-offset"), default=None, metavar="DX",
                   help="new task instance: the box starts DX [m] to the side of the nominal task; the "
                        "references are conditioned on it (beyond the thesis)")
    p.add_argument("--shelf-height-offset", type=_offset("--shelf-height-offset"), default=None, metavar="DH",
                   help="new task instance: the shelf top moves DH [m] up (the plant changes); the references "
                        "are conditioned on it")
    p.add_argument("--no-condition", action="store_true",
                   help="run the offsets with the unconditioned mean, for comparison")

    p = sub.add_parser("reproduce", help="run the whole pipeline and write a report")
    p.add_argument("--out", default="reproduce_out", help="output directory (default: reproduce_out)")
    p.add_argument("--seed", type=_seed, default=0)
    p.add_argument("--no-video", action="store_true", help="skip rendering the MP4 videos")
    p.add_argument("--force", action="store_true", help="overwrite a previous run in --out")
    p.add_argument("--ablation", default=None, metavar="FILE",
                   help="an ablation.json of 'impact-lfd ablate' (or its directory) to show in the report")
    p.add_argument("--sweep", default=None, metavar="DIR",
                   help="with --task dual_panda: the --out directory of a finished 'impact-lfd sweep --task "
                        "dual_panda' to show in the report")
    _add_variant(p)
    _add_ref_acceleration(p)
    _add_params(p)
    _add_detector(p)
    _add_cache(p)

    p = sub.add_parser("ablate", help="success and cost of each departure from the thesis, over seeds")
    p.add_argument("--seeds", required=True, help="seed range A..B (inclusive), e.g. 0..19")
    p.add_argument("--out", required=True, help="output directory (ablation.json; rerunning resumes)")
    p.add_argument("--departures", default=None,
                   help="comma-separated subset of: " + ", ".join(_departures("planar")) + "; with --task "
                        "dual_panda: " + ", ".join(_departures("dual_panda")) + " (default all)")
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    _add_params(p)

    p = sub.add_parser("detect-eval", help="kinematic impact detectors against the contact-derived events")
    p.add_argument("--seeds", required=True, help="seed range A..B (inclusive), e.g. 0..19")
    p.add_argument("--out", required=True, help="output directory (detect.json, detect.png; rerunning resumes)")
    p.add_argument("--workers", type=_positive_int, default=2, help="worker processes (default 2)")
    p.add_argument("--no-online", action="store_true", help="skip the online RS runs driven by the best detector")
    _add_params(p)

    p = sub.add_parser("export-demos", help="write a demonstrations file as long-format CSV")
    p.add_argument("demos", help="demonstrations .npz written by 'impact-lfd demos' or 'import-demos'")
    p.add_argument("--out", required=True, help="output .csv (one row per sample; see the README for the columns)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")

    p = sub.add_parser("import-demos", help="read demonstrations from long-format CSV (your own data)")
    p.add_argument("csv", help="CSV with the columns demo, t, x_b, ..., y_2, u_1x, ..., u_2y "
                               "[, lambda_N1, lambda_N2] [, <q name>_dot] (README, 'Your own demonstrations')")
    p.add_argument("--out", required=True, help="output demonstrations .npz (for 'impact-lfd learn')")
    p.add_argument("--detector", choices=DETECTORS.names(), default="contact",
                   help="impact detector for the modes and events (default contact: the indentations from q)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_variant(p)
    _add_params(p)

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
    p.add_argument("--controllers", default=None,
                   help="comma-separated controllers (default rs,classical,classical_interim; rs for the "
                        "generalization space, whose runs are rs:conditioned and CONTROLLER:unconditioned): "
                        + ", ".join(CONTROLLERS.names()))
    p.add_argument("--space", default=None, metavar="NAME|FILE.toml",
                   help="perturbation space (default 'default'; with --task dual_panda 'dual_panda'): "
                        + ", ".join(SPACES.names()) + ", or a TOML file")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    _add_detector(p)

    p = sub.add_parser("bench", help="time a control step against its floor (mj_step + bare QP solve)")
    p.add_argument("--out", default="bench.json", help="output JSON (default bench.json)")
    p.add_argument("--quick", action="store_true", help="fewer repeats, no reproduce timing")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_solver(p)
    _add_envview_commands(sub)
    for sp in sub.choices.values():
        sp.add_argument("--task", default="planar", metavar="|".join(TASKS),
                        help="task (default planar): " + "; ".join(f"{k}: {v}" for k, v in TASKS.items()))
    return ap


#: the tasks of ``--task`` (planar the default); the commands that run each
TASKS = {"planar": "the thesis's planar box-and-shelf task",
         "dual_panda": "two Franka Pandas grab a box and place it on a shelf (bench, demos, learn, execute, "
                       "reproduce, sweep, ablate)"}
TASK_COMMANDS = {"dual_panda": ("bench", "demos", "learn", "execute", "reproduce", "sweep", "ablate")}


def _check_task(args) -> None:
    task = getattr(args, "task", "planar")
    if task not in TASKS:
        raise InputError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
    allowed = TASK_COMMANDS.get(task)
    if allowed is not None and args.command not in allowed:
        raise InputError(f"'{args.command}' does not run the {task} task yet (in progress); it runs with: "
                         f"{', '.join(allowed)}")


# --------------------------------------------------------------------------


def cmd_validate(args) -> int:
    from impact_lfd.io import check_output_dir
    from impact_lfd.validate import CASES, check_tolerances, write_validation

    cases = tuple(args.cases) if args.cases else CASES
    bad = [c for c in cases if c not in CASES]
    if bad:
        raise InputError(f"unknown case(s) {bad}; valid cases: {', '.join(CASES)}")
    params = _params(args.variant, args)
    out = check_output_dir(args.out, force=args.force, marker="validate.json")
    _config(out, params)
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

    params = _with_detector(_params(args.variant, args), args)
    if args.solver is not None:
        params = params.replace(controller=params.controller.replace(qp_solver=args.solver))
    out = check_output_file(args.out, suffix=".npz", force=args.force)
    t0 = time.perf_counter()
    logs = generate_demos(args.n, args.seed, params, args.plant,
                          on_demo=lambda d, lg: print(demo_line(d, lg), flush=True), detector=args.detector)
    npz, js = save_demos(out, logs, params, args.seed, args.plant)
    _config(npz, params)
    st = demo_statistics(logs)
    print(f"{st['n_success']}/{st['n']} succeeded; first_ee {st['first_ee']}, first_corner "
          f"{st['first_corner']}, first_ee_contact spread {st['first_ee_contact_spread_s'] * 1e3:.1f} ms; "
          f"wrote {npz} and {js} ({time.perf_counter() - t0:.1f} s)")
    if st["n_success"] < st["n"]:
        print(f"impact-lfd: {st['n'] - st['n_success']} demonstration(s) failed; they are kept in "
              f"{npz} and marked failed", file=sys.stderr)
        return max(_failure_code(lg.failure) for lg in logs if not lg.success)
    return 0


def cmd_learn(args) -> int:
    from impact_lfd.learning import learn_command

    learn_command(args.demos, args.out, force=args.force, overrides=lambda p: _overridden(p, args))
    from impact_lfd.learning import load_model

    _config(Path(args.out), _params_of(load_model(args.out)))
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

    out = check_output_file(args.out, suffix=".npz", force=args.force)
    model = load_model(args.model)
    params = _with_ref_acceleration(_overridden(_params_of(model), args), args)
    t0 = time.perf_counter()
    params = _with_detector(params, args)
    offsets = args.box_x_offset is not None or args.shelf_height_offset is not None
    header = {"model": str(args.model), "scenario": args.scenario, "controller": args.controller,
              "plant": args.plant}
    if offsets:
        from impact_lfd.execution import run_conditioned
        from impact_lfd.generalization import task_params

        if args.scenario != "nominal":
            raise InputError("--box-x-offset / --shelf-height-offset run the nominal scenario on a new task "
                             f"instance; drop --scenario {args.scenario}")
        dx, dh = args.box_x_offset or 0.0, args.shelf_height_offset or 0.0
        log, m = run_conditioned(model, dx, dh, condition=not args.no_condition, controller=args.controller,
                                 plant=args.plant, params=params, solver=args.solver, detector=args.detector)
        args.scenario = m["scenario"]
        header.update(scenario=m["scenario"], box_x_offset=dx, shelf_height_offset=dh,
                      conditioned=not args.no_condition)
        params = task_params(params, dh)
    elif args.no_condition:
        raise InputError("--no-condition needs --box-x-offset and/or --shelf-height-offset")
    else:
        log, m = run_execution(model, args.scenario, args.controller, args.plant, params, solver=args.solver,
                               detector=args.detector)
    header["params"] = params.to_dict()
    js = out.with_suffix(".json")
    save_rollouts(out, [log], kind="execution", header=header)
    write_json(js, m)
    _config(out, params)
    ev = " ".join(f"{k}={v:.3f}" if v is not None else f"{k}=--" for k, v in m["events"].items())
    pk = m["peak_error_near_impacts"]
    print(f"{args.scenario} / {args.controller} / {args.plant} / detector {args.detector}: "
          f"{'ok' if m['success'] else 'FAIL'} {ev}")
    if not m["success"]:
        print(f"  failure: {m['failure']}")
    place = f"{m['placement_error_m'] * 1e3:.2f} mm" if m["success"] else "–"
    print(f"  first_ee={m['first_ee']} first_corner={m['first_corner']} placement error "
          f"{place}; peak error near impacts: position "
          f"{_fmt(pk['position'], 1e3)} mm, velocity {_fmt(pk['velocity'])} m/s; peak input "
          f"{_fmt(m['peak_input_near_impacts_N'])} N")
    print(f"wrote {out} and {js} ({time.perf_counter() - t0:.1f} s)")
    return 0 if m["success"] else _failure_code(m["failure"])


#: the typed errors that end a rollout as a numerical failure (``RolloutLog.failure`` starts with the name)
_NUMERICAL = ("QPError", "SimulationDiverged", "MissingEventError", "LearningError", "DomainError")


def _failure_code(failure: str | None) -> int:
    """Exit code of a failed run: 3 when a numerical failure ended it, else 1 (the task failed)."""
    return EXIT_NUMERICAL if failure and failure.split(":", 1)[0] in _NUMERICAL else EXIT_FAILURE


def _fmt(x, scale: float = 1.0) -> str:
    return "--" if x is None else f"{x * scale:.3g}"


def cmd_reproduce(args) -> int:
    from impact_lfd.pipeline import baseline_failed, peak_velocity_ratios, reproduce

    if args.sweep is not None:
        raise InputError("--sweep is an option of reproduce --task dual_panda; a planar sweep's figures are in "
                         "its --out, and `python scripts/render_readme.py --robustness DEFAULT_DIR TIMING_DIR` "
                         "renders its tables")
    params = _with_detector(_with_ref_acceleration(_params(args.variant, args), args), args)
    ablation = None
    if args.ablation is not None:
        from impact_lfd.ablation import load_ablation

        ablation = load_ablation(args.ablation)             # checked before anything runs
    s = reproduce(args.out, seed=args.seed, params=params, video=not args.no_video, force=args.force,
                  progress=True, detector=args.detector, ablation=ablation, cache=_cache(args))
    _config(Path(args.out), params)
    ok = {sc: {c: bool(m.get("success")) for c, m in d.items()} for sc, d in s.get("executions", {}).items()}
    for sc, d in ok.items():
        print(f"{sc:>20s}: " + ", ".join(f"{c} {'ok' if v else 'FAIL'}" for c, v in d.items()))
    for b in [c for c in CONTROLLERS.names() if c != "rs"]:
        rat, failed = peak_velocity_ratios(s, b), baseline_failed(s, b)
        print(f"peak velocity error near impacts, RS / {b}: "
              + ", ".join(f"{sc} {_fmt(r)}{' (baseline failed)' if failed.get(sc) else ''}"
                          for sc, r in rat.items()))
    if args.detector != "contact":
        print(f"impact detector: {args.detector} (demonstrations, learning and every execution)"
              + "".join(f"; {k} keeps contact" for k in s.get("detector_fallback") or {}))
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
    names = check_departures(args.departures.split(",") if args.departures else None, args.task)
    if args.task == "dual_panda":
        from impact_lfd.dual_panda.params import DualPandaParams

        params = _overridden(DualPandaParams(), args)
    else:
        params = _overridden(_params("stabilized"), args)
    res = ablate(args.out, seeds, names, params=params, workers=args.workers, task=args.task)
    if params is not None:
        _config(Path(args.out), params)
    for name, d in res["departures"].items():
        line = ", ".join(f"{v}: demos {_fmt(d['demo_success'][str(v)])}, RS {_fmt(d['rs_success'][str(v)])}"
                         for v in d["values"])
        print(f"{name} [{d['unit']}] (default {d['chosen']}): {line}")
    print(f"wrote {Path(args.out) / 'ablation.json'}")
    return 0


def cmd_detect_eval(args) -> int:
    from impact_lfd.ablation import parse_seeds
    from impact_lfd.detect_eval import detect_eval

    seeds = parse_seeds(args.seeds)
    from impact_lfd.params import Params

    res = detect_eval(args.out, seeds, params=_overridden(Params(), args), workers=args.workers,
                      online=not args.no_online)
    for name, d in res["detectors"].items():
        for noise, b in (("no noise", d), ("noise", d["noisy"])):
            print(f"{name:>10s} ({noise}): {b['events']} events, missed {b['missed']}, false {b['false']}, "
                  f"mean |error| {_fmt(b['mean_abs_error_s'], 1e3)} ms, max {_fmt(b['max_abs_error_s'], 1e3)} ms")
    if res.get("online"):
        o = res["online"]
        print(f"RS driven online by {o['detector']!r} (seed {o['seed']}): success "
              + ", ".join(f"{noise} {o['success'][noise]:.0%}" for noise in ("clean", "noisy")))
    print(f"wrote {Path(args.out) / 'detect.json'} and {Path(args.out) / 'detect.png'}")
    return 0


def cmd_export_demos(args) -> int:
    from impact_lfd.csvio import export_csv
    from impact_lfd.io import check_output_file
    from impact_lfd.log import load_rollouts

    out = check_output_file(args.out, suffix=".csv", force=args.force)
    logs, _ = load_rollouts(args.demos)
    export_csv(logs, out)
    print(f"wrote {len(logs)} demonstrations, {sum(len(lg) for lg in logs)} samples, to {out}")
    return 0


def cmd_import_demos(args) -> int:
    from impact_lfd.csvio import import_csv
    from impact_lfd.demos import demo_line, save_demos
    from impact_lfd.io import check_output_file

    params = _params(args.variant, args)
    out = check_output_file(args.out, suffix=".npz", force=args.force)
    logs = import_csv(args.csv, params, args.detector)
    for d, lg in enumerate(logs):
        print(demo_line(d, lg))
    npz, js = save_demos(out, logs, params, None, "imported")
    _config(npz, params)
    print(f"imported {len(logs)} demonstrations from {args.csv}; wrote {npz} and {js}")
    return 0


def _sweep_space(args):
    """``--space`` (default: the task's) resolved, and checked to perturb ``--task``'s task."""
    from impact_lfd.perturbations import resolve_space

    task = args.task
    space = resolve_space(args.space or ("dual_panda" if task == "dual_panda" else "default"), task)
    if space.family != task:
        mine = ", ".join(SPACES.names(task))
        raise InputError(f"space {space.name!r} perturbs the {space.family} task, not {task}; "
                         + (f"add --task {space.family}" if task == "planar" else
                            f"with --task {task} use --space {mine} (or a TOML file with task = \"{task}\")"))
    return space


def cmd_sweep(args) -> int:
    from impact_lfd.sweep import sweep

    out = Path(args.out)
    space = _sweep_space(args)
    s = sweep(args.model, args.runs, args.seed, out, space=space, controllers=args.controllers,
              workers=args.workers, dask=args.dask, dask_timeout=args.dask_timeout, figures=not args.no_figures,
              detector=args.detector, sensor_noise=_sensor_noise(args))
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

    out = check_output_file(args.out, suffix=".json", force=args.force)
    if args.task == "dual_panda":
        return _bench_dual_panda(args, out)
    res = bench(solver=args.solver or "piqp", quick=args.quick,
                progress=lambda s: print(f"  bench: {s}", file=sys.stderr))
    write_json(out, res)
    for k, v in res["step_us"].items():
        print(f"{k:>12s} step {v['median']:6.1f} us (floor {res['floor_us'][k]:6.1f} us, "
              f"{res['step_over_floor'][k]:.2f}x): " + ", ".join(f"{p} {v[p]:.1f}" for p in
                                                               ("physics", "readout", "reference", "qp_build",
                                                                "qp_solve", "other") if p in v))
    print(f"RS rollout {res['rollout_s']['mujoco']:.3f} s on MuJoCo ({res['realtime_factor_mujoco']:.1f}x real "
          f"time; {res['realtime_factor_mujoco_warm']:.1f}x run again, the ProMP memo warm), "
          f"{res['rollout_s']['ode']:.2f} s on the ODE plant; learn {res['learn_s']:.2f} s; "
          f"2 workers {res['workers']['speedup_2_over_1']:.2f}x one; wrote {out}")
    return 0


def _bench_dual_panda(args, out) -> int:
    from impact_lfd.dual_panda.bench import bench_dual_panda
    from impact_lfd.io import write_json

    res = bench_dual_panda(solver=args.solver, quick=args.quick,
                           progress=lambda s: print(f"  bench: {s}", file=sys.stderr))
    write_json(out, res)
    parts = ", ".join(f"{k} {v:.1f}" for k, v in res["parts_us_median"].items())
    solves = ", ".join(f"{k} {v:.1f}" for k, v in res["lift_solve_us_median"].items())
    print(f"dual_panda lifting step {1e3 * res['lift_step_ms_median']:.1f} us median ({res['solver']}); "
          f"parts [us]: {parts}; lifting solve [us]: {solves}; rollout {res['rollout_s']:.2f} s for "
          f"{res['rollout_simulated_s']:.2f} s simulated; wrote {out}")
    return 0


COMMANDS = {"validate": cmd_validate, "demos": cmd_demos, "learn": cmd_learn, "execute": cmd_execute,
            "reproduce": cmd_reproduce, "bench": cmd_bench, "ablate": cmd_ablate, "detect-eval": cmd_detect_eval,
            "export-demos": cmd_export_demos, "import-demos": cmd_import_demos, "sweep": cmd_sweep}


# --------------------------------------------------------------------------
# view, export-model (one block)


def _add_envview_commands(sub) -> None:
    from impact_lfd.viewer import KEYS

    p = sub.add_parser("view", help="replay a saved run in MuJoCo's viewer (contacts and forces drawn)",
                       description="Replay a run in MuJoCo's passive viewer with the contact points and "
                                   "forces drawn. Keys: " + "; ".join(f"{k}: {v}" for k, v in KEYS.items())
                                   + ". Needs a display; without one, watch the videos of 'reproduce'.")
    p.add_argument("run", help="run .npz of 'impact-lfd execute' (or demonstrations .npz of 'impact-lfd demos')")
    p.add_argument("--index", type=_int_at_least(0, "index"), default=0,
                   help="which rollout of the file (default 0)")
    p.add_argument("--rate", type=float, default=1.0, help="initial playback rate (default 1 = real time)")

    p = sub.add_parser("export-model", help="write the compiled MJCF of the actual parameters")
    p.add_argument("--out", required=True, help="output .xml (parent folders are created)")
    p.add_argument("--force", action="store_true", help="overwrite an existing --out")
    _add_variant(p)


def cmd_view(args) -> int:
    from impact_lfd.viewer import view

    view(args.run, index=args.index, rate=args.rate)
    return 0


def cmd_export_model(args) -> int:
    from impact_lfd import __version__
    from impact_lfd.model import export_model

    out = Path(args.out)
    if out.suffix.lower() != ".xml":
        raise InputError(f"output file {out} must end in .xml")
    path = export_model(out, _params(args.variant), force=args.force,
                        comment=f"compiled MJCF of impact-lfd {__version__}, variant {args.variant}; "
                                "the values are the actual ones (assets/box_shelf.xml holds placeholders)")
    print(f"wrote {path}")
    return 0


COMMANDS.update({"view": cmd_view, "export-model": cmd_export_model})


def main(argv: Sequence[str] | None = None) -> int:
    from impact_lfd import _blas

    # one BLAS thread per process: the environment before numpy is first imported (the console
    # entry imports nothing that imports numpy before this), threadpoolctl where it already is
    _blas.pin_env()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_task_of(argv))
    debug = "--debug" in argv                  # accepted anywhere on the line
    try:
        args = parser.parse_args([a for a in argv if a != "--debug"])
        with _blas.limited(), _warnings_as_lines(debug):
            _check_task(args)
            if getattr(args, "task", "planar") == "dual_panda" and args.command in ("demos", "learn", "execute",
                                                                             "reproduce"):
                from impact_lfd.dual_panda.commands import run

                return run(args)
            return COMMANDS[args.command](args)
    except (InputError, ParameterError, DataFileError, RenderUnavailable) as e:
        _report(debug)
        print(f"impact-lfd: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except ImpactLfdError as e:
        _report(debug)
        print(f"impact-lfd: {type(e).__name__}: {e}", file=sys.stderr)
        return getattr(e, "exit_code", EXIT_NUMERICAL)
    except KeyboardInterrupt:
        _report(debug)
        print("impact-lfd: interrupted; every file written so far is complete", file=sys.stderr)
        return 130


def _report(debug: bool) -> None:
    if debug:
        import traceback

        traceback.print_exc()


class _warnings_as_lines:
    """Python warnings as one line each on stderr (``impact-lfd: warning: ...``), or as usual with --debug."""

    def __init__(self, debug: bool):
        self.debug = debug

    def __enter__(self):
        import warnings

        self._cm = warnings.catch_warnings()
        self._cm.__enter__()
        self._mj = None
        if not self.debug:
            def show(message, category, filename, lineno, file=None, line=None):
                print(f"impact-lfd: warning: {message}", file=sys.stderr)

            warnings.showwarning = show
            # MuJoCo's own warnings (printed to stdout by default) as one line on stderr as well; the
            # plants still turn them into SimulationDiverged through the data's warning counters
            import mujoco

            self._mj = (mujoco, mujoco.get_mju_user_warning())
            mujoco.set_mju_user_warning(lambda msg: print(f"impact-lfd: warning: MuJoCo: {str(msg).strip()}",
                                                          file=sys.stderr))
        return self

    def __exit__(self, *exc):
        if self._mj is not None:
            mujoco, old = self._mj
            mujoco.set_mju_user_warning(old)
        return self._cm.__exit__(*exc)
