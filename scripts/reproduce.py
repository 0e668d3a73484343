"""Run the whole impact-aware LfD reproduction (demos, learning, executions, cross-validation,
figures, report, videos) into one output directory; same as ``impact-lfd reproduce``."""

from __future__ import annotations

import argparse
import sys


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="reproduce_out", help="output directory (default: reproduce_out)")
    ap.add_argument("--seed", type=int, default=0, help="random seed of the demonstrations")
    ap.add_argument("--no-video", action="store_true", help="skip rendering the MP4 videos")
    ap.add_argument("--force", action="store_true", help="overwrite a previous run in --out")
    ap.add_argument("--variant", choices=("stabilized", "as_written"), default="stabilized")
    a = ap.parse_args(argv)
    from impact_lfd.cli import main as cli_main

    cmd = ["reproduce", "--out", a.out, "--seed", str(a.seed), "--variant", a.variant]
    cmd += ["--no-video"] if a.no_video else []
    cmd += ["--force"] if a.force else []
    return cli_main(cmd)


if __name__ == "__main__":
    sys.exit(main())
