"""The bad inputs tried on every command, and what each answers: ``docs/results/bad_inputs.json``.

    python scripts/bad_inputs.py            # run every case, write the JSON (the README's table)
    python scripts/bad_inputs.py --check    # exit 1 if an answer differs from the committed JSON

Each case is a command line (``{tmp}`` is a scratch folder holding the files
below) that must exit with code 2 and print exactly one line. ``tests/test_bad_inputs.py``
reruns every case of the committed JSON and checks both, and that the line
still says what the JSON records, so the README's table cannot drift.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "results" / "bad_inputs.json"

#: (what is wrong, argv)
CASES: list[tuple[str, list[str]]] = [
    ("unknown command", ["fly"]),
    ("no command", []),
    ("unknown option", ["demos", "--colour", "red"]),
    ("negative seed", ["demos", "--seed", "-1"]),
    ("seed not a number", ["demos", "--seed", "abc"]),
    ("zero demonstrations", ["demos", "--n", "0"]),
    ("unknown plant", ["demos", "--plant", "bullet"]),
    ("unknown solver", ["demos", "--solver", "gurobi"]),
    ("unknown detector", ["demos", "--detector", "psychic"]),
    ("sensor noise with the contact detector", ["demos", "--sensor-noise", "1e-4,1e-3"]),
    ("malformed sensor noise", ["demos", "--detector", "observer", "--sensor-noise", "x"]),
    ("output not .npz", ["demos", "--out", "{tmp}/d.txt"]),
    ("output exists", ["demos", "--out", "{tmp}/exists.npz"]),
    ("output is a folder", ["demos", "--out", "{tmp}/folder.npz"]),
    ("output under a file", ["demos", "--out", "{tmp}/file.txt/d.npz"]),
    ("unknown parameter key", ["demos", "--set", "controller.kpp=1"]),
    ("unknown parameter group", ["demos", "--set", "controler.kp=1"]),
    ("parameter of the wrong type", ["demos", "--set", "controller.kp=fast"]),
    ("parameter out of range", ["demos", "--set", "controller.kd=-1"]),
    ("tuple of the wrong length", ["demos", "--set", "promp.Z=[50]"]),
    ("unknown choice in a parameter", ["demos", "--set", "departures.loop_point=initial"]),
    ("--set without a section", ["demos", "--set", "kp=1"]),
    ("missing parameter file", ["demos", "--params", "{tmp}/none.toml"]),
    ("parameter file not TOML", ["demos", "--params", "{tmp}/bad.toml"]),
    ("parameter file with an unknown key", ["demos", "--params", "{tmp}/typo.toml"]),
    ("unknown variant", ["validate", "--variant", "softer"]),
    ("unknown validation case", ["validate", "--out", "{tmp}/v", "--cases", "explode"]),
    ("validation output is a file", ["validate", "--out", "{tmp}/file.txt"]),
    ("missing demonstrations file", ["learn", "{tmp}/none.npz", "--out", "{tmp}/m.npz"]),
    ("corrupted demonstrations file", ["learn", "{tmp}/junk.npz", "--out", "{tmp}/m.npz"]),
    ("a model given as demonstrations", ["learn", "{tmp}/model_kind.npz", "--out", "{tmp}/m.npz"]),
    ("missing model", ["execute", "{tmp}/none.npz", "--out", "{tmp}/r.npz"]),
    ("corrupted model", ["execute", "{tmp}/junk.npz", "--out", "{tmp}/r.npz"]),
    ("truncated model", ["execute", "{tmp}/cut.npz", "--out", "{tmp}/r.npz"]),
    ("unknown scenario", ["execute", "{tmp}/none.npz", "--scenario", "earthquake"]),
    ("unknown controller", ["execute", "{tmp}/none.npz", "--controller", "pid"]),
    ("unknown reference acceleration", ["execute", "{tmp}/none.npz", "--ref-acceleration", "jerk"]),
    ("reproduce into a file", ["reproduce", "--out", "{tmp}/file.txt"]),
    ("reproduce over a previous run", ["reproduce", "--out", "{tmp}/prev"]),
    ("reproduce: --cache with --no-cache", ["reproduce", "--out", "{tmp}/r", "--cache", "{tmp}/c", "--no-cache"]),
    ("reproduce: cache folder is a file", ["reproduce", "--out", "{tmp}/r", "--cache", "{tmp}/file.txt"]),
    ("empty seed range", ["ablate", "--seeds", "5..2", "--out", "{tmp}/a"]),
    ("malformed seed range", ["ablate", "--seeds", "zero..nine", "--out", "{tmp}/a"]),
    ("unknown departure", ["ablate", "--seeds", "0..1", "--departures", "gravity", "--out", "{tmp}/a"]),
    ("zero workers", ["ablate", "--seeds", "0..1", "--workers", "0", "--out", "{tmp}/a"]),
    ("detect-eval: empty seed range", ["detect-eval", "--seeds", "3..1", "--out", "{tmp}/e"]),
    ("detect-eval: resume with other parameters", ["detect-eval", "--seeds", "0..0", "--out", "{tmp}/det"]),
    ("detect-eval: unknown threshold objective", ["detect-eval", "--seeds", "0..0", "--out", "{tmp}/e",
                                                 "--set", "detector.observer_learn=bogus"]),
    ("bench output not .json", ["bench", "--out", "{tmp}/b.txt"]),
    ("export-demos: missing file", ["export-demos", "{tmp}/none.npz", "--out", "{tmp}/x.csv"]),
    ("export-demos: output not .csv", ["export-demos", "{tmp}/none.npz", "--out", "{tmp}/x.txt"]),
    ("import-demos: missing file", ["import-demos", "{tmp}/none.csv", "--out", "{tmp}/d2.npz"]),
    ("import-demos: missing columns", ["import-demos", "{tmp}/cols.csv", "--out", "{tmp}/d2.npz"]),
    ("import-demos: NaN in the data", ["import-demos", "{tmp}/nan.csv", "--out", "{tmp}/d2.npz"]),
    ("import-demos: time going back", ["import-demos", "{tmp}/back.csv", "--out", "{tmp}/d2.npz"]),
    ("import-demos: wrong sampling rate", ["import-demos", "{tmp}/rate.csv", "--out", "{tmp}/d2.npz"]),
    ("import-demos: no impacts", ["import-demos", "{tmp}/still.csv", "--out", "{tmp}/d2.npz"]),
    ("view: missing run", ["view", "{tmp}/none.npz"]),
    ("export-model: output not .xml", ["export-model", "--out", "{tmp}/scene.txt"]),
    ("sweep: zero runs", ["sweep", "{tmp}/none.npz", "--runs", "0", "--out", "{tmp}/s"]),
    ("sweep: unknown space", ["sweep", "{tmp}/none.npz", "--runs", "2", "--space", "chaos", "--out", "{tmp}/s"]),
    ("sweep: unknown controller", ["sweep", "{tmp}/none.npz", "--runs", "2", "--controllers", "rs,pid",
                                   "--out", "{tmp}/s"]),
    ("sweep: sensor noise with the contact detector", ["sweep", "{tmp}/none.npz", "--runs", "2", "--sensor-noise",
                                                        "1e-4,1e-3", "--out", "{tmp}/s"]),
    ("reproduce: unknown detector", ["reproduce", "--detector", "psychic", "--out", "{tmp}/r"]),
    ("sweep: bad Dask address", ["sweep", "{tmp}/none.npz", "--runs", "2", "--dask", "http://x", "--out", "{tmp}/s"]),
    ("dual_panda: a contact time constant MuJoCo would clamp",
     ["demos", "--task", "dual_panda", "--set", "contact.solreffriction=[0.0004,1.0]", "--out", "{tmp}/dp.npz"]),
    ("reproduce --task dual_panda: --sweep not a sweep's folder",
     ["reproduce", "--task", "dual_panda", "--sweep", "{tmp}/folder.npz", "--out", "{tmp}/rp"]),
]


def _row(t: float, q, u=(0.0, 0.0, 0.0, 0.0), demo: int = 0) -> str:
    return ",".join(str(x) for x in (demo, t, *q, *u))


def make_files(tmp: Path) -> None:
    """The files the cases name (no valid model is needed: every case fails before using one)."""
    import numpy as np

    from impact_lfd.csvio import COLUMNS
    from impact_lfd.io import save_npz

    (tmp / "exists.npz").write_bytes(b"x")
    (tmp / "folder.npz").mkdir()
    (tmp / "file.txt").write_text("x")
    (tmp / "junk.npz").write_bytes(b"\x00not a zip\xff" * 8)
    save_npz(tmp / "model_kind.npz", {"a": np.zeros(2)}, kind="learned_model", schema_version=1)
    (tmp / "cut.npz").write_bytes((tmp / "model_kind.npz").read_bytes()[:60])
    (tmp / "bad.toml").write_text("[controller\nkp = 1\n")
    (tmp / "typo.toml").write_text("[sim]\ndtt = 0.001\n")
    (tmp / "det").mkdir()
    (tmp / "det" / "detect_config.json").write_text('{"params": {}}')
    (tmp / "prev").mkdir()
    (tmp / "prev" / "summary.json").write_text("{}")
    head = ",".join(COLUMNS)
    q = (0.4, 0.05, 0.0, 0.2, 0.1, 0.6, 0.1)
    rows = [_row(k * 1e-3, q) for k in range(10)]
    (tmp / "cols.csv").write_text(head.replace("theta_b,", "") + "\n")
    (tmp / "nan.csv").write_text("\n".join([head, *rows[:3], rows[3].replace("0.05", "nan", 1), *rows[4:]]) + "\n")
    (tmp / "back.csv").write_text("\n".join([head, rows[0], rows[2], rows[1], *rows[3:]]) + "\n")
    (tmp / "rate.csv").write_text("\n".join([head, *[_row(k * 2e-3, q) for k in range(10)]]) + "\n")
    (tmp / "still.csv").write_text("\n".join([head, *rows]) + "\n")


def run_case(argv: list[str], tmp: Path) -> tuple[int, list[str]]:
    """(exit code, stderr lines) of ``impact-lfd ARGV`` in this process, ``{tmp}`` substituted."""
    from impact_lfd.cli import main

    args = [a.replace("{tmp}", str(tmp)) for a in argv]
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(args)
        except SystemExit as e:                  # argparse's --help/--version only
            code = int(e.code or 0)
    text = err.getvalue().replace(str(tmp), "{tmp}")
    return code, [ln for ln in text.splitlines() if ln.strip()]


def run_all() -> list[dict]:
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        make_files(tmp)
        rows = []
        for what, argv in CASES:
            code, lines = run_case(argv, tmp)
            rows.append({"what": what, "argv": argv, "exit_code": code, "lines": len(lines),
                         "message": lines[-1] if lines else ""})
        return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    rows = run_all()
    if args.check:
        old = json.loads(OUT.read_text())["cases"]
        if old != rows:
            print(f"{OUT} is out of date; run python scripts/bad_inputs.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(json.dumps({"cases": rows}, indent=1, ensure_ascii=False) + "\n")
    bad = [r for r in rows if r["exit_code"] != 2 or r["lines"] != 1]
    print(f"wrote {OUT}: {len(rows)} cases, {len(bad)} not a one-line exit 2")
    for r in bad:
        print(f"  {r['what']}: exit {r['exit_code']}, {r['lines']} lines: {r['message']}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
