"""Cross-validate the MuJoCo plant against the independent ODE model (drop, corner drop, squeeze,
push, ...); same as ``impact-lfd validate``."""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="validate_out", help="output directory (default: validate_out)")
    ap.add_argument("--cases", nargs="+", default=None, help="subset of cases to run")
    ap.add_argument("--force", action="store_true", help="overwrite a previous validation in --out")
    ap.add_argument("--variant", choices=("stabilized", "as_written"), default="stabilized")
    a = ap.parse_args(argv)
    from impact_lfd.cli import main as cli_main

    cmd = ["validate", "--out", a.out, "--variant", a.variant]
    cmd += ["--cases", *a.cases] if a.cases else []
    cmd += ["--force"] if a.force else []
    return cli_main(cmd)


if __name__ == "__main__":
    sys.exit(main())
