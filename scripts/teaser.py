"""The README's teaser: RS grasps and places the box where the textbook time-indexed baseline fails.

    python scripts/teaser.py [--model MODEL.npz] [--scenario disturbed] [--out docs/teaser.gif]

Renders the two executions side by side (offscreen, MUJOCO_GL=egl) at a small size and
writes an animated GIF (Pillow) of at most 2 MB.
"""

from __future__ import annotations

import argparse
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", default=None, help="a learned model (default: learn seed 0)")
    ap.add_argument("--scenario", default="disturbed")
    ap.add_argument("--out", default=str(ROOT / "docs" / "teaser.gif"))
    ap.add_argument("--width", type=int, default=360)
    ap.add_argument("--height", type=int, default=300)
    ap.add_argument("--fps", type=float, default=12.0)
    args = ap.parse_args()

    import numpy as np
    from PIL import Image

    import impact_lfd as il
    from impact_lfd.execution import make_controller, tracking_error
    from impact_lfd.render import _iter_panels

    model = il.load(args.model) if args.model else il.learn(il.generate_demos(n=5, seed=0))
    logs, series = [], []
    for ctl in ("rs", "classical"):
        log, _ = il.execute(model, args.scenario, ctl)
        _, _, ev = tracking_error(log, make_controller(ctl, model, il.Params()))
        logs.append(log)
        series.append({"|e_vel| [m/s]": ev})
    frames = list(_iter_panels(logs, None, ["reference spreading", "time-indexed (textbook)"], width=args.width,
                               height=args.height, fps=args.fps, slow_factor=8.0, slow_window=0.05, overlay=True,
                               shadows=False, chart=True, series=series))
    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)).convert("P", palette=Image.Palette.ADAPTIVE,
                                                                      colors=64) for f in frames]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(out, save_all=True, append_images=images[1:], duration=int(1000 / args.fps), loop=0,
                   optimize=True)
    size = out.stat().st_size
    print(f"wrote {out}: {len(images)} frames, {size / 1e6:.2f} MB")
    if size > 2e6:
        raise SystemExit("the teaser is over 2 MB: lower --width/--height or --fps")


if __name__ == "__main__":
    main()
