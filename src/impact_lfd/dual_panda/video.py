"""The videos of ``reproduce --task dual_panda``: logged states replayed offscreen from a 3-D free camera.

Each frame sets ``qpos``/``qvel`` from a log of ``DIR/runs`` (linear interpolation between samples), runs
``mj_forward`` so that the contacts and their forces exist, and renders with MuJoCo's contact-point and
contact-force visualisation on (:func:`impact_lfd.render._scene_option`); the text overlay (time, mode,
slow motion) and the SUCCESS / FAIL badge are :mod:`impact_lfd.render`'s. Playback is real time except
within :data:`SLOW_WINDOW` of each event, where it is :data:`SLOW_FACTOR` times slower. Rendering needs an
offscreen GL context (``MUJOCO_GL=egl``); without one the stage records the error and everything else stays.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from impact_lfd import render  # noqa: E402
from impact_lfd.dual_panda.control import MODE_NAMES  # noqa: E402
from impact_lfd.dual_panda.params import DualPandaParams  # noqa: E402
from impact_lfd.errors import ImpactLfdError, RenderUnavailable  # noqa: E402

__all__ = ["render_run_video", "render_videos", "frame_times", "WIDTH", "HEIGHT", "FPS"]

WIDTH, HEIGHT, FPS = 1280, 720, 30
SLOW_FACTOR, SLOW_WINDOW = 4.0, 0.04        # 4x slower within 40 ms of each event
#: the free camera: looking at the middle between the table and the shelf, from the front left, above
CAMERA = {"lookat": (0.5, 0.0, 0.4), "distance": 2.3, "azimuth": 110.0, "elevation": -30.0}
FORCE_M_PER_N = 0.002                       # contact-force arrow length [m/N] (30 N -> 6 cm)


def frame_times(runs) -> np.ndarray:
    """Simulation time of each frame over the union of the runs' spans, slow near every run's events."""
    return _times_and_slow(runs)[0]


def _model(params: DualPandaParams, width: int, height: int) -> mujoco.MjModel:
    from impact_lfd.dual_panda.model import build_model

    m = build_model(params)
    scl = float(m.stat.meansize)
    m.vis.scale.contactwidth = render.CONTACT_RADIUS / scl
    m.vis.scale.contactheight = render.CONTACT_HEIGHT / scl
    m.vis.scale.forcewidth = render.FORCE_WIDTH / scl
    m.vis.map.force = FORCE_M_PER_N * float(m.stat.meanmass)
    m.vis.global_.offwidth = max(int(m.vis.global_.offwidth), width)
    m.vis.global_.offheight = max(int(m.vis.global_.offheight), height)
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
    m.geom_rgba[box, 3] = render.BOX_ALPHA          # translucent: the contacts behind it show
    return m


def _camera() -> mujoco.MjvCamera:
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = CAMERA["lookat"]
    cam.distance, cam.azimuth, cam.elevation = CAMERA["distance"], CAMERA["azimuth"], CAMERA["elevation"]
    return cam


def _state(run, t: float, data: mujoco.MjData) -> int:
    """Set data to the run's state at t (linear between samples; the box quaternion renormalised); returns the
    sample index at or before t (held at the last sample past the run's end)."""
    i = int(np.clip(np.searchsorted(run.t, t, side="right") - 1, 0, len(run.t) - 1))
    j = min(i + 1, len(run.t) - 1)
    w = 0.0 if j == i else float(np.clip((t - run.t[i]) / (run.t[j] - run.t[i]), 0.0, 1.0))
    q = (1 - w) * run.q[i] + w * run.q[j]
    data.qpos[:] = q
    data.qvel[:] = (1 - w) * run.qd[i] + w * run.qd[j]
    return i


def _panel(renderer, model, data, cam, opt, run, t: float, label: str, box_q: int, height: int,
           slow: bool) -> np.ndarray:
    i = _state(run, t, data)
    data.qpos[box_q + 3:box_q + 7] /= np.linalg.norm(data.qpos[box_q + 3:box_q + 7])   # interpolated quaternion
    mujoco.mj_forward(model, data)
    renderer.update_scene(data, camera=cam, scene_option=opt)
    img = renderer.render()
    ended = t > float(run.t[-1]) + 1e-9
    status = f"t = {t:6.3f} s   mode: {MODE_NAMES[int(run.mode[i])]}"
    if slow:
        status += f"   x{SLOW_FACTOR:g} slower"
    lines = [label, status]
    if ended:
        lines.append(f"run ended at t = {float(run.t[-1]):.3f} s" + (f": {run.reason}" if run.reason else ""))
    img = render._overlay(np.ascontiguousarray(img), lines, height)
    return render._badge(img, run, height)


def render_run_video(runs, labels, params: DualPandaParams, path, *, width: int = WIDTH,
                     height: int = HEIGHT) -> dict[str, Any]:
    """Render ``runs`` side by side (one: the whole frame) to ``path``; returns its path, the frames rendered,
    and the frames, width and height the written file decodes to (:func:`impact_lfd.pipeline._decoded`).

    Raises:
        RenderUnavailable: no offscreen GL context.
        VideoCheckFailed: the written file does not decode to the frames and size rendered.
    """
    from impact_lfd.dual_panda.robot import PandaRobot
    from impact_lfd.pipeline import _decoded

    render._check_size(width, height)
    n = len(runs)
    pw = (width // n) // 2 * 2
    model = _model(params, pw, height)
    data = mujoco.MjData(model)
    box_q = PandaRobot(params, model).box_qadr
    renderer = render._new_renderer(model, pw, height)
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False      # shadows: ~4x slower on llvmpipe
    cam, opt = _camera(), render._scene_option()
    cam.distance *= 1.0 + 0.4 * (n - 1)             # a narrower panel: step back to keep the scene in view
    t_k, slow = _times_and_slow(runs)

    def frames():
        for t, s in zip(t_k, slow, strict=True):
            panels = [_panel(renderer, model, data, cam, opt, r, float(t), lab, box_q, height, bool(s))
                      for r, lab in zip(runs, labels, strict=True)]
            img = np.concatenate(panels, axis=1)
            if img.shape[1] < width:
                img = np.pad(img, ((0, 0), (0, width - img.shape[1]), (0, 0)), constant_values=255)
            yield img

    try:
        p = render.write_video(path, frames(), fps=FPS)
    finally:
        renderer.close()
    info = {"frames_rendered": len(t_k), **_decoded(p)}
    if info["frames"] != len(t_k) or (info["width"], info["height"]) != (width, height):
        raise VideoCheckFailed(f"{p}: decodes to {info['frames']} frames of {info['width']}x{info['height']}, "
                               f"rendered {len(t_k)} of {width}x{height}")
    return {"path": str(p), **info}


class VideoCheckFailed(ImpactLfdError):
    """A written video does not decode to the frames rendered."""


def _times_and_slow(runs):
    t0, t1 = min(float(r.t[0]) for r in runs), max(float(r.t[-1]) for r in runs)
    ev = [e for r in runs for e in r.events.values() if e is not None and math.isfinite(e)]
    return render._times(t0, t1, ev, FPS, SLOW_FACTOR, SLOW_WINDOW)


def render_videos(out: Path, summary: dict[str, Any], params: DualPandaParams, progress: bool = True
                  ) -> dict[str, Any]:
    """The videos of a run in ``out``: nominal RS, and RS | textbook ``classical`` side by side (without the
    torque-rate limit where ``classical`` fails with it). Returns ``{"files": {name: info}, "note": ...}`` or
    ``{"error": msg}`` without GL."""
    from impact_lfd.dual_panda.reproduce import _say, load_run

    try:
        render.check_gl()
    except RenderUnavailable as e:
        return {"error": str(e)}
    vdir = Path(out) / "videos"
    vdir.mkdir(exist_ok=True)
    runs = Path(out) / "runs"
    rs = load_run(runs / "nominal_rs.npz") if (runs / "nominal_rs.npz").exists() else None
    cl_on = (summary.get("executions") or {}).get("nominal", {}).get("classical")
    if cl_on is not None and cl_on.get("success") and (runs / "nominal_classical.npz").exists():
        cl, cl_label, cl_what = load_run(runs / "nominal_classical.npz"), "classical - nominal", \
            "with the torque-rate limit on"
    elif (runs / "nominal_classical_no_limit.npz").exists():
        cl = load_run(runs / "nominal_classical_no_limit.npz")
        cl_label = "classical - nominal, limit OFF"
        cl_what = ("with the torque-rate limit OFF: with it on, `classical` fails in this run ("
                   + str((cl_on or {}).get("reason")) + ")")
    else:
        cl = None
    files: dict[str, Any] = {}
    jobs = []
    if rs is not None:
        jobs.append(("rs_nominal", [rs], ["RS - nominal"],
                     "RS on the nominal scenario: the plates hit the box, squeeze, lift, carry it over the "
                     "shelf, lower it onto the shelf and release it; contact points and force arrows drawn"))
        if cl is not None:
            jobs.append(("side_by_side_nominal", [rs, cl], ["RS - nominal", cl_label],
                         f"RS (left) and the textbook `classical` (right) on a common clock, `classical` {cl_what}"))
    for name, rr, labels, caption in jobs:
        try:
            info = render_run_video(rr, labels, params, vdir / f"{name}.mp4")
            info["path"] = str(Path(info["path"]).relative_to(out))
            files[name] = {**info, "expected_frames": info["frames_rendered"], "caption": caption}
        except ImpactLfdError as e:
            files[name] = {"error": f"{type(e).__name__}: {e}"}
        _say(progress, f"  video {name}: {files[name]}")
    missing = [n for n in ("rs_nominal", "side_by_side_nominal") if n not in files]
    note = (f"{WIDTH}x{HEIGHT} at {FPS} fps from a free 3-D camera, real time except {SLOW_FACTOR:g}x slower "
            f"within {SLOW_WINDOW * 1e3:.0f} ms of each event; the badge says whether the run placed the box.")
    if missing:
        note += f" Not rendered (their runs are missing): {', '.join(missing)}."
    return {"files": files, "note": note}
