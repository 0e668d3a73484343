"""Golden logs: record the seed-0 pipeline once, prove later that a refactor moved nothing.

``record(path)`` runs the seed-0 demonstrations (``N_DEMOS``), learns the model
and executes every scenario with every controller on MuJoCo (and ``nominal``
on the ODE plant), then stores per log:

* the SHA-256 of every array (bit-for-bit parity),
* the events, ``first_ee``, ``first_corner``, success,
* every ``DECIMATE``-th sample of every float array (parity to a tolerance
  where a solver path changed).

``compare(path)`` reruns the same and reports, per log, whether it is
bit-identical, else the largest absolute difference on the stored samples.

Run ``python tests/golden/golden.py compare`` after a refactor: it compares with the record of this
machine's piqp build and OpenBLAS core (:data:`RECORDS`), every bit where both are the record's.
``python tests/golden/golden.py record [PATH]`` makes a record (before a change, for a build without one).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

if __name__ == "__main__":
    # one BLAS thread, as the command line and the tests run, set before numpy and scipy load their
    # OpenBLAS: a second thread rounds the products apart, and no log then has its record's bits
    from impact_lfd._blas import pin_env

    pin_env()

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
DEFAULT = HERE / "seed0.npz"
DECIMATE = 10
#: the arrays that must stay bit for bit: the trajectory, the inputs, the contact forces and the modes
BITWISE = ("t", "q", "qd", "u", "lambda_N", "lambda_T", "mode")
#: the logged indentations come from a scalar readout since the control-core refactor (numpy's 2 x 2
#: products use a fused multiply-add): they may differ in the last bit; they feed the event signs only
DELTA_TOL = 1e-15
#: the MuJoCo the record was made with: bit parity holds on it (the test extra installs it)
RECORDED_MUJOCO = "4.0.1"
#: on another MuJoCo the contacts round differently and the stiff impacts amplify it: measured on
#: 4.1.0 over the 25 logs, q 1.9e-8 m, qd 5.4e-6 m/s, u 9.1e-5 N, lambda_N 3.8e-4 N, lambda_T 1.5e-4 N,
#: delta 3.8e-9 m, with every event, success and length equal; the bounds are 5x those
CROSS_VERSION_TOL = {"t": 0.0, "q": 1e-7, "qd": 3e-5, "u": 5e-4, "lambda_N": 2e-3, "lambda_T": 1e-3,
                     "delta": 2e-8, "mode": 0.0}
#: the records, as (piqp build, BLAS core, file). piqp loads its AVX-512 build where the CPU has AVX-512F, else
#: its AVX2 build (``piqp.instruction_set``). The first record (``seed0.npz``) passed bit for bit on the
#: machines of every stop up to stop 24 and fails on an AVX2-only machine, so it was made with the AVX-512
#: build. piqp's build alone moves the logs by as much (its generic build against its AVX2 build on one
#: machine, RS nominal: q 5.8e-11 m on MuJoCo, 1.25e-7 m on the ODE plant); OpenBLAS and numpy also pick their
#: kernels by the CPU.
#: The BLAS core is the OpenBLAS kernels a record was made with, None where not recorded. The
#: AVX2 record was made in stop 26 on an AVX2-only AMD EPYC (OpenBLAS 0.3.31 'Haswell' kernels) by commit
#: 8e630f1, before that stop's speed-ups. The AVX-512 'Haswell' record was made in stop 27, by the same commit,
#: on an AMD EPYC with AVX-512F (piqp's AVX-512 build) where OpenBLAS runs its 'Haswell' kernels: there
#: every log differs from the first record, at the same events (demo0: the same q, qd and u, lambda_T off by
#: 3.6e-15 N, delta by 1.1e-16 m), on 8e630f1 as on later commits, so the first record's BLAS core (not
#: recorded) is another. Every record holds the same events, successes and lengths
RECORDS = (("avx512f", None, "seed0.npz"), ("avx2", "Haswell", "seed0_avx2.npz"),
           ("avx512f", "Haswell", "seed0_avx512f_haswell.npz"))
#: with another piqp build the QP answers round differently (within the solver's tolerance) and the impacts
#: amplify it: measured with the AVX2 build over the 25 logs (stop 25), q 3.3e-10 m on MuJoCo and 1.2e-7 m on
#: the ODE plant, qd 2.2e-5 m/s, u 8.8e-5 N, lambda_N 4.1e-4 N, lambda_T 3.2e-4 N, delta 1.0e-8 m, with every
#: event, success and length equal; the bounds are 5x those
CROSS_BUILD_TOL = {"t": 0.0, "q": 6e-7, "qd": 1.1e-4, "u": 4.4e-4, "lambda_N": 2.1e-3, "lambda_T": 1.6e-3,
                   "delta": 5e-8, "mode": 0.0}

ARRAYS = ("t", "q", "qd", "u", "lambda_N", "lambda_T", "delta", "mode")


def record_for(build: str, core: str | None = None) -> tuple[str, str | None, str]:
    """The record to compare with under piqp ``build`` and OpenBLAS ``core``: the one made with both; else the
    build's record whose core was not recorded; else any of the build's; else the first (``seed0.npz``)."""
    for match in (lambda r: r[0] == build and r[1] == core and core is not None,
                  lambda r: r[0] == build and r[1] is None,
                  lambda r: r[0] == build):
        for r in RECORDS:
            if match(r):
                return r
    return RECORDS[0]


def record_path(build: str, core: str | None = None) -> Path:
    """The file of :func:`record_for`'s record."""
    return HERE / record_for(build, core)[2]


def blas_core() -> str | None:
    """The OpenBLAS core this process runs (threadpoolctl's ``architecture``, e.g. 'Haswell'), or None."""
    from threadpoolctl import threadpool_info

    cores = {p.get("architecture") for p in threadpool_info() if p.get("internal_api") == "openblas"}
    return cores.pop() if len(cores) == 1 else None


def tolerance(mujoco_version: str, build: str, core: str | None = None) -> dict[str, float] | None:
    """The per-array bounds a rerun must meet against :func:`record_path`'s record.

    None (every bit) on the record's MuJoCo where :func:`record_for`'s record was made with the same piqp build
    (and, where the record names one, the same OpenBLAS ``core``); else the larger of :data:`CROSS_VERSION_TOL`
    (another MuJoCo) and :data:`CROSS_BUILD_TOL` (another piqp build or BLAS core).
    """
    rec = record_for(build, core)
    same_build = rec[0] == build and (rec[1] is None or rec[1] == core)
    parts = ([CROSS_VERSION_TOL] if mujoco_version != RECORDED_MUJOCO else []) + \
        ([CROSS_BUILD_TOL] if not same_build else [])
    if not parts:
        return None
    return {a: max(p[a] for p in parts) for a in ARRAYS}


def parity_failures(rep: dict, bounds: dict[str, float] | None) -> list[str]:
    """What breaks parity in ``diff``'s report, one line per failure (empty: parity holds).

    Always: the same length, events and success. With ``bounds`` None (see :func:`tolerance`) every bit of
    :data:`BITWISE` and the indentations within :data:`DELTA_TOL`; otherwise each array within its bound.
    """
    out = []
    for name, r in rep.items():
        for key in ("same_length", "events_equal", "success_equal"):
            if not r[key]:
                out.append(f"{name}: not {key}")
        if bounds is None:
            out += [f"{name}: {a} not bit for bit (max diff {r['per_array'][a]:.3g})" for a in BITWISE
                    if not r["bitwise_arrays"][a]]
            if r["per_array"]["delta"] > DELTA_TOL:
                out.append(f"{name}: delta off by {r['per_array']['delta']:.3g} > {DELTA_TOL:g}")
        else:
            out += [f"{name}: {a} off by {r['per_array'][a]:.3g} > {tol:g}" for a, tol in bounds.items()
                    if r["per_array"][a] > tol]
    return out


def _digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(a.dtype.str.encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def golden_params():
    """The parameters the record was made with (the defaults when it was recorded), spelled out so that
    a later change of the defaults does not move the comparison."""
    from impact_lfd.params import Departures, Params

    p = Params()
    return p.replace(departures=Departures(name="stabilized", ee_joint_damping=100.0, ground_damping=25.0,
                                           loop_baumgarte_kd=75.0, loop_point="current"),
                     promp=p.promp.replace(Z=(50, 200), h=1e-4, lambda_reg=0.0, t_bw=(-0.2, 0.0), t_fw=(0.6, 2.2)))


def run_all(controllers=None, scenarios=None, ode=True):
    """{name: RolloutLog} for the seed-0 demonstrations and executions."""
    from impact_lfd.demos import generate_demos, task_statistics
    from impact_lfd.execution import run_execution
    from impact_lfd.learning import fit_classical, learn
    from impact_lfd.pipeline import N_DEMOS

    params = golden_params()
    logs = generate_demos(N_DEMOS, 0, params, "mujoco", progress=False)
    out = {f"demo{d}": lg for d, lg in enumerate(logs)}
    model = learn(logs, params, provenance={"task": task_statistics(logs)})
    model.classical = fit_classical(logs, params)
    for sc in scenarios:
        for ctl in controllers:
            out[f"{sc}/{ctl}/mujoco"] = run_execution(model, sc, ctl, "mujoco", params)[0]
    if ode:
        for ctl in controllers[:2]:
            out[f"nominal/{ctl}/ode"] = run_execution(model, "nominal", ctl, "ode", params)[0]
    return out


def summarize(logs) -> tuple[dict, dict[str, np.ndarray]]:
    meta, arrays = {}, {}
    for name, lg in logs.items():
        meta[name] = {"sha256": {a: _digest(getattr(lg, a)) for a in ARRAYS},
                      "events": {k: (None if not math.isfinite(v) else v) for k, v in lg.events.items()},
                      "first_ee": lg.first_ee, "first_corner": lg.first_corner,
                      "success": bool(lg.success), "n": len(lg)}
        for a in ARRAYS:
            arrays[f"{name}|{a}"] = np.asarray(getattr(lg, a))[::DECIMATE]
    return meta, arrays


#: the controllers a record holds, in its order (the ODE plant runs the first two)
CONTROLLERS = ("rs", "classical_interim", "classical")
#: the names the records store -> today's (the controllers were renamed after the first record)
RENAME = {"classical": "classical_interim", "classical_no_interim": "classical"}


def _stored(name: str) -> str:
    """A log's name under the records' controller names."""
    back = {v: k for k, v in RENAME.items()}
    parts = name.split("/")
    if len(parts) == 3:
        parts[1] = back.get(parts[1], parts[1])
    return "/".join(parts)


def record(path, scenarios=None):
    """Run :data:`CONTROLLERS` and store their logs in ``path`` under the records' names."""
    from impact_lfd.execution import SCENARIOS

    logs = run_all(list(CONTROLLERS), list(scenarios or SCENARIOS))
    meta, arrays = summarize({_stored(k): v for k, v in logs.items()})
    np.savez_compressed(path, __meta__=np.array(json.dumps(meta)), **arrays)
    return meta


def load(path=DEFAULT):
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["__meta__"]))
        arrays = {k: z[k] for k in z.files if k != "__meta__"}
    return meta, arrays


def diff(logs, path=DEFAULT, rename=None):
    """{name: {"bitwise": bool, "max_abs": float, "events_equal": bool, ...}} against the record.

    ``rename`` maps a recorded controller name to today's (for renamed controllers).
    """
    meta, arrays = load(path)
    rename = rename or {}
    report = {}
    for name, m in meta.items():
        parts = name.split("/")
        if len(parts) == 3:
            parts[1] = rename.get(parts[1], parts[1])
        new = "/".join(parts)
        lg = logs.get(new)
        if lg is None:
            continue
        bitwise = all(_digest(getattr(lg, a)) == m["sha256"][a] for a in ARRAYS)
        max_abs = 0.0
        per_array = {}
        same_len = len(lg) == m["n"]
        if same_len:
            for a in ARRAYS:
                ref = arrays[f"{name}|{a}"]
                cur = np.asarray(getattr(lg, a))[::DECIMATE]
                d = np.abs(cur.astype(float) - ref.astype(float))
                d = d[np.isfinite(d)]
                per_array[a] = float(d.max()) if d.size else 0.0
                max_abs = max(max_abs, per_array[a])
        ev = {k: (None if not math.isfinite(v) else v) for k, v in lg.events.items()}
        report[new] = {"bitwise": bitwise, "same_length": same_len, "max_abs": max_abs if same_len else math.inf,
                       "per_array": per_array,
                       "bitwise_arrays": {a: _digest(getattr(lg, a)) == m["sha256"][a] for a in ARRAYS},
                       "events_equal": ev == m["events"] and lg.first_ee == m["first_ee"]
                       and lg.first_corner == m["first_corner"], "success_equal": bool(lg.success) == m["success"]}
    return report


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else "compare"
    import mujoco

    from impact_lfd.control.solvers import piqp_build

    path = Path(sys.argv[2]) if len(sys.argv) > 2 else record_path(piqp_build(), blas_core())
    if cmd == "record":
        # a new record of a build is made BEFORE a change, on the code the last record passed with
        meta = record(path)
        print(f"recorded {len(meta)} logs to {path} (piqp build {piqp_build()}, OpenBLAS core {blas_core()}); "
              "add (build, core, file) to RECORDS")
    else:
        from impact_lfd.execution import SCENARIOS

        meta, _ = load(path)
        rep = diff(run_all(list(CONTROLLERS), list(SCENARIOS)), path, rename=RENAME)
        for k, v in rep.items():
            pa = " ".join(f"{a}={x:.2g}" for a, x in v["per_array"].items() if a not in ("t", "mode"))
            print(f"{k:45s} bitwise={v['bitwise']!s:5s} events={v['events_equal']} success={v['success_equal']} {pa}")
        tol = tolerance(mujoco.__version__, piqp_build(), blas_core())
        bad = parity_failures(rep, tol)
        how = f"against {path.name}: " + ("bit for bit" if tol is None else (
            f"within the bounds for MuJoCo {mujoco.__version__}, piqp build {piqp_build()}, OpenBLAS core "
            f"{blas_core()} (the records: MuJoCo {RECORDED_MUJOCO}, {RECORDS})"))
        print(f"PARITY OK ({how})" if not bad and len(rep) == len(meta) else
              f"PARITY FAILED ({how}): {bad or 'missing logs'}")
