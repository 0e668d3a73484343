"""Tests of the offscreen videos (impact_lfd.render)."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from impact_lfd import render
from impact_lfd.errors import ParameterError, RenderUnavailable
from impact_lfd.log import EVENTS, RolloutLog


def make_log(T: float = 0.3, dt: float = 0.002, events: dict | None = None, pen: float = 2e-4) -> RolloutLog:
    """The box carried from (0.4, 0.05) to (0.85, 1.05), gripped by both end effectors.

    The end effectors press ``pen`` into the box's sides and the box presses
    5e-5 m into the floor at the start and into the shelf at the end, so that
    MuJoCo finds contacts with non-zero forces.
    """
    t = np.arange(0.0, T + 1e-12, dt)
    n = t.size
    s = t / T if T > 0 else np.zeros(n)
    xb = 0.4 + 0.45 * np.clip((s - 0.3) / 0.5, 0, 1)
    yb = 0.05 + 1.05 * np.clip(s / 0.6, 0, 1) - 0.05 * np.clip((s - 0.8) / 0.1, 0, 1)
    yb[(s < 0.02) | (s > 0.95)] -= 5e-5
    q = np.zeros((n, 7))
    q[:, 0], q[:, 1] = xb, yb
    q[:, 3], q[:, 4] = xb - 0.05 + pen, yb
    q[:, 5], q[:, 6] = xb + 0.05 - pen, yb
    mode = np.zeros((n, 2), dtype=int)
    mode[s > 0.1] = (1, 0)
    z4 = np.zeros((n, 4))
    ev = {e: math.nan for e in EVENTS}
    ev.update(events or {})
    return RolloutLog(t=t, q=q, qd=np.zeros((n, 7)), u=z4, lambda_N=z4, lambda_T=z4, delta=z4,
                      mode=mode, events=ev)


@pytest.fixture(scope="module")
def gl():
    try:
        render.check_gl()
    except RenderUnavailable as e:
        pytest.skip(f"no OpenGL context for offscreen rendering: {e}")


# --------------------------------------------------------------------------
# frame times (no GL needed)


def test_frame_times_real_time_without_events():
    lg = make_log(T=1.0)
    ft = render.frame_times(lg, fps=30, slow_factor=10, slow_window=0.04)
    assert len(ft) == 31
    np.testing.assert_allclose(np.diff(ft), 1 / 30)
    assert ft[0] == 0.0 and ft[-1] == pytest.approx(1.0)


def test_frame_times_slow_motion_window():
    lg = make_log(T=1.0, events={"first_ee_contact": 0.5})
    ft = render.frame_times(lg, fps=30, slow_factor=10, slow_window=0.04)
    # playback: 0.92 s real time + 0.08 s x 10 = 1.72 s -> 51.6 -> 52 frames
    assert len(ft) == math.floor(30 * (0.92 + 10 * 0.08)) + 1 == 52
    d = np.diff(ft)
    inside = (ft[1:] > 0.47) & (ft[:-1] < 0.53)
    np.testing.assert_allclose(d[inside], 1 / 300, atol=1e-12)
    outside = (ft[1:] < 0.45) | (ft[:-1] > 0.55)
    np.testing.assert_allclose(d[outside], 1 / 30, atol=1e-12)
    assert np.all(d > 0)


def test_frame_times_merge_clip_and_ignore_nan():
    # windows [0.46, 0.54] and [0.47, 0.55] merge to 0.09 s; the one at t = 0 is clipped to [0, 0.04]
    ev = {"first_ee_contact": 0.5, "grasp_complete": 0.51, "first_shelf_contact": 0.0, "placed": math.nan}
    lg = make_log(T=1.0, events=ev)
    ft = render.frame_times(lg, fps=30, slow_factor=10, slow_window=0.04)
    slow = 0.09 + 0.04
    assert len(ft) == math.floor(30 * ((1.0 - slow) + 10 * slow) + 1e-9) + 1
    assert len(render.frame_times(lg, fps=30, slow_factor=1, slow_window=0.04)) == 31


def test_frame_times_bad_arguments():
    lg = make_log()
    for kw in ({"fps": 0}, {"slow_factor": -1}, {"slow_window": math.nan}):
        with pytest.raises(ParameterError):
            render.frame_times(lg, **kw)


# --------------------------------------------------------------------------
# GL availability


def test_check_gl_raises_when_renderer_cannot_be_made(monkeypatch):
    import mujoco

    def broken(*args, **kwargs):
        raise mujoco.FatalError("an OpenGL platform library has not been loaded into this process")

    monkeypatch.setattr(render, "_GL_OK", set())
    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(RenderUnavailable, match="--no-video") as info:
        render.check_gl()
    assert "MUJOCO_GL" in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(RenderUnavailable):
        render.render_frames(make_log(T=0.0))


def test_check_gl_disabled_backend_in_subprocess():
    code = textwrap.dedent("""
        from impact_lfd import render
        from impact_lfd.errors import RenderUnavailable
        try:
            render.check_gl()
        except RenderUnavailable as e:
            print("UNAVAILABLE", e)
        else:
            print("AVAILABLE")
    """)
    env = dict(os.environ, MUJOCO_GL="disable")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("UNAVAILABLE") and "--no-video" in out.stdout


def test_backend_from_env_even_if_mujoco_was_imported_first(gl):
    # mujoco imported with MUJOCO_GL unset binds GLFW (needs a display); render must still use EGL
    code = textwrap.dedent("""
        import mujoco
        from impact_lfd import render
        render.check_gl()
        print("OK", __import__("os").environ["MUJOCO_GL"])
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM")}
    if os.environ.get("MUJOCO_GL", "egl") != "egl":
        pytest.skip("this machine renders with MUJOCO_GL=" + os.environ["MUJOCO_GL"])
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "OK egl"


# --------------------------------------------------------------------------
# rendering


def test_ten_frame_video_round_trip(gl, tmp_path):
    lg = make_log(T=0.3)
    assert len(render.frame_times(lg, fps=30)) == 10
    path = render.render_rollout(lg, None, tmp_path / "sub" / "v.mp4", fps=30, width=320, height=180)
    assert path.exists() and path.stat().st_size > 0
    video = render.read_video(path)
    assert video.shape == (10, 180, 320, 3) and video.dtype == np.uint8
    assert video.max() > 50 and video.mean() > 10  # not all black


def test_ten_frame_video_at_1280x720_with_strip_chart_and_badge(gl, tmp_path):
    lg = make_log(T=0.3, events={"first_ee_contact": 0.1})
    lg.u[:] = np.linspace(0, 50, lg.t.size)[:, None]
    lg.success = False
    lg.failure = "missing event(s): placed"
    lg.meta["disturbance"] = [[0.09, 0.21, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]  # frames 3-6: a push on the box
    ev = np.abs(np.sin(lg.t * 20))
    n = len(render.frame_times(lg, fps=30, slow_window=0.0))
    path = render.render_rollout(lg, None, tmp_path / "v720.mp4", fps=30, slow_window=0.0,
                                 series={"||e_vel|| [m/s]": ev})
    video = render.read_video(path)
    assert video.shape == (n, 720, 1280, 3) and n == 10
    assert video.std() > 10                                          # not blank
    h = render._chart_height(720)
    chart = video[:, -h:].astype(int)
    red = (chart[..., 0] > 150) & (chart[..., 1] < 90) & (chart[..., 2] < 90)
    blue = (chart[..., 2] > 120) & (chart[..., 0] < 80)
    assert red.sum() > 100 and blue.sum() > 100                    # ||u|| and ||e_vel|| drawn
    assert not np.array_equal(chart[0], chart[-1])                 # the cursor moves
    top = video[:, :60, -400:].astype(int)                         # the FAIL badge, red, top right
    assert ((top[..., 0] > 150) & (top[..., 1] < 80) & (top[..., 2] < 80)).sum() > 200
    scene = video[:, :-h]
    push = np.array([_orange(f).sum() for f in scene])  # the push arrow while it acts (the box then leaves the view)
    assert push[3:5].min() > 300 and push[[0, 1, 8, 9]].max() < 50, push


def test_render_frames_shape_and_contacts_visible(gl):
    frames = render.render_frames(make_log(T=0.0), None, width=640, height=360, overlay=False, view="side")
    assert frames.shape == (1, 360, 640, 3) and frames.dtype == np.uint8
    f = frames[0].astype(int)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    magenta = (r > 140) & (g < 100) & (b > 140)  # contact-force arrows (rgba contactforce)
    assert magenta.sum() >= 5
    # no contacts -> no arrows
    far = make_log(T=0.0)
    far.q[:, [1, 4, 6]] += 0.3
    far.q[:, 3] -= 0.3
    far.q[:, 5] += 0.3
    f = render.render_frames(far, None, width=640, height=360, overlay=False, view="side")[0].astype(int)
    assert ((f[..., 0] > 140) & (f[..., 1] < 100) & (f[..., 2] > 140)).sum() == 0


def test_side_by_side_holds_last_frame(gl, tmp_path):
    long, short = make_log(T=0.2), make_log(T=0.1)
    panels = list(render._iter_panels([long, short], None, ["long", "short"], width=160, height=90,
                                      fps=30, slow_factor=10, slow_window=0.04, overlay=True, shadows=False))
    assert len(panels) == len(render.frame_times(long, fps=30)) == 7
    assert panels[0].shape == (90, 320, 3)
    np.testing.assert_array_equal(panels[-1][:, 160:], panels[-2][:, 160:])  # the short log is held
    assert not np.array_equal(panels[-1][:, :160], panels[-2][:, :160])      # the long one moves
    path = render.render_side_by_side([long, short], ["long", "short"], None, tmp_path / "sbs.mp4",
                                      fps=30, width=160, height=90)
    assert render.read_video(path).shape == (7, 90, 320, 3)
    with pytest.raises(ParameterError):
        render.render_side_by_side([long], ["a", "b"], None, tmp_path / "x.mp4")


def _orange(f: np.ndarray) -> np.ndarray:
    """Pixels of the external-force arrows and labels (render.PUSH_COLOR)."""
    f = f.astype(int)
    return (f[..., 0] > 230) & (f[..., 1] > 90) & (f[..., 1] < 150) & (f[..., 2] < 50)


def _box(f: np.ndarray) -> np.ndarray:
    """Pixels of the (translucent, yellow-orange) box."""
    f = f.astype(int)
    return (f[..., 0] > 200) & (f[..., 1] > 150) & (f[..., 1] < 215) & (f[..., 2] < 140)


def test_follow_view_differs_from_side_view_and_zooms_on_the_box(gl):
    lg = make_log(T=0.0)
    kw = {"width": 640, "height": 360, "overlay": False}
    side = render.render_frames(lg, None, view="side", **kw)[0]
    follow = render.render_frames(lg, None, view="follow", inset=False, **kw)[0]
    with_inset = render.render_frames(lg, None, view="follow", **kw)[0]
    assert not np.array_equal(side, follow)
    assert _box(follow).sum() > 20 * max(1, _box(side).sum())      # the box fills the zoomed view
    assert _box(follow).sum() > 0.06 * follow.shape[0] * follow.shape[1]
    h, w = with_inset.shape[:2]                                      # the whole scene, bottom right
    assert not np.array_equal(with_inset[h // 2:, w // 2:], follow[h // 2:, w // 2:])
    np.testing.assert_array_equal(with_inset[: h // 3, : w // 3], follow[: h // 3, : w // 3])
    with pytest.raises(ParameterError):
        render.render_frames(lg, None, view="top", **kw)


def test_external_force_arrow_and_scale_drawn(gl):
    lg = make_log(T=0.0)
    quiet = render.render_frames(lg, None, width=640, height=360, chart=False)[0]
    lg.meta["disturbance"] = [[-1.0, 1.0, 30.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]   # 30 N along +x on the box
    pushed = render.render_frames(lg, None, width=640, height=360, chart=False)[0]
    assert _orange(quiet).sum() < 20
    assert _orange(pushed).sum() > 200
    # the arrow runs to the right of the box's centre, FORCE_PX_PER_N px per newton (per 720 px)
    cols = np.nonzero(_orange(pushed).any(axis=0))[0]
    assert cols.max() - cols.min() >= 30 * render.FORCE_PX_PER_N * 360 / 720 * 0.9
    late = render.render_frames(lg, None, width=640, height=360, chart=False, view="side")[0]
    assert _orange(late).sum() > 50                                  # drawn in the whole-scene view too


def test_gap_annotated_when_an_end_effector_stops_short(gl):
    lg = make_log(T=0.0, pen=-0.0047)        # both end effectors 4.7 mm short of the box
    lg.delta[:, :2] = -0.0047
    kw = {"width": 640, "height": 360, "chart": False, "inset": False}

    def red(f):   # the gap's dimension lines and label (GAP_COLOR), below the FAIL badge
        f = f[60:].astype(int)
        return ((f[..., 0] > 180) & (f[..., 1] < 40) & (f[..., 2] < 40)).sum()

    short = red(render.render_frames(lg, None, **kw)[0])
    assert short > 100
    lg.events["grasp_complete"] = 0.0        # a run that grasped: no gap drawn
    assert red(render.render_frames(lg, None, **kw)[0]) < 0.1 * short
