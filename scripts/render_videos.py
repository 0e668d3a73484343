"""Render the videos of an existing reproduction directory (DIR/demos.npz and DIR/runs/*.npz
written by ``impact-lfd reproduce --no-video``) into DIR/videos and record them in DIR/summary.json."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("dir", help="output directory of 'impact-lfd reproduce'")
    ap.add_argument("--scenario", default=None, help="scenario of the RS vs classical videos "
                                                     "(default: the pipeline's, 'disturbed')")
    a = ap.parse_args(argv)
    from impact_lfd.errors import ImpactLfdError
    from impact_lfd.pipeline import render_videos_from_dir

    try:
        v = render_videos_from_dir(Path(a.dir), scenario=a.scenario)
    except ImpactLfdError as e:
        print(f"render_videos: error: {e}", file=sys.stderr)
        return 2
    if "error" in v:
        print(f"render_videos: no rendering available: {v['error']}", file=sys.stderr)
        return 1
    for name, info in v["files"].items():
        print(f"{name}: {info}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
