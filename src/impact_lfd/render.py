"""Offscreen videos of rollouts: a camera that follows the box, contacts, slow motion at impacts.

Each frame sets MuJoCo's ``qpos`` (and ``qvel``/``ctrl`` where the log has
them) from a :class:`~impact_lfd.log.RolloutLog`, runs ``mj_forward`` so that
the contacts and their forces exist, and renders with MuJoCo's contact-point
and contact-force visualisation on: by default from a camera that follows the
box and both end effectors (``view="follow"``, with the whole scene from the
``side`` camera as an inset), or from the ``side`` camera alone
(``view="side"``). The overlay draws the external disturbance of
``log.meta["disturbance"]`` as orange arrows and the gap of an end effector
that stopped short of the box, in mm; all force arrows have one scale on
screen (:data:`FORCE_PX_PER_N`), shown in a legend. The forces shown are
MuJoCo's contact model evaluated at the logged state (also for logs of the
ODE plant).

The ``side`` camera is made orthographic and re-posed on the compiled model
(:func:`configure_model`); the follow view moves it and sets its height per frame.
Playback is real time except within ``+-slow_window`` of each event of
``log.events``, where it is ``slow_factor`` times slower (:func:`frame_times`).

OpenGL
------
Rendering needs an offscreen OpenGL context. MuJoCo picks its backend from
``MUJOCO_GL`` when ``mujoco`` is *imported*; this module sets
``MUJOCO_GL=egl`` unless the user set it, and, because ``mujoco`` may have
been imported earlier (with the default GLFW backend, which needs a display),
creates its renderers with the GL context class of the backend that
``MUJOCO_GL`` names at render time. Headless EGL through Mesa (llvmpipe,
CPU) needs, on Debian/Ubuntu, ``libegl1 libopengl0 libegl-mesa0
libgl1-mesa-dri``; on an NVIDIA machine the driver's EGL is used.
:func:`check_gl` raises :class:`~impact_lfd.errors.RenderUnavailable` with
those instructions when no context can be created.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is imported (if it is not yet)

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from impact_lfd.errors import ParameterError, RenderUnavailable  # noqa: E402
from impact_lfd.log import MODES, RolloutLog  # noqa: E402
from impact_lfd.model import ACTUATOR_NAMES, build_model, dof_adr, qpos_adr  # noqa: E402
from impact_lfd.params import Params  # noqa: E402

__all__ = [
    "CAMERA", "check_gl", "configure_model", "frame_times", "render_frames", "render_rollout",
    "read_video", "render_side_by_side", "write_video",
]

# --------------------------------------------------------------------------
# camera and visual scales (applied to the compiled model at render time)

#: the "side" camera: orthographic (true x-z positions, no perspective), looking
#: along +y, pitched down a little so the floor and the shelf top show; with an
#: orthographic camera fovy is the height of the view [m].
#: MJCF: <camera name="side" mode="fixed" projection="orthographic" pos=... xyaxes=... fovy=...>
_PITCH = math.radians(8.0)
CAMERA = {
    "pos": (0.75, -3.0, 0.58 + 3.0 * math.tan(_PITCH)),
    "xyaxes": (1.0, 0.0, 0.0, 0.0, round(math.sin(_PITCH), 4), round(math.cos(_PITCH), 4)),
    "fovy": 1.32,
    "orthographic": True,
}
#: contact visualisation sizes in metres (MuJoCo scales them by model.stat.meansize)
CONTACT_RADIUS = 0.015   # radius of the contact-point disc [m]
CONTACT_HEIGHT = 0.005   # thickness of the contact-point disc [m]
FORCE_WIDTH = 0.008      # radius of the contact-force arrows [m]
FORCE_LENGTH = 0.004     # arrow length per newton [m/N] (20 N -> 8 cm, a 100 N impact -> 0.4 m)
#: the same sizes in pixels (per 720 px of frame height) that every view draws them with
CONTACT_PX = (7.0, 2.5, 3.0)
BOX_ALPHA = 0.55         # the box is drawn translucent so the arrows inside it show

#: the follow view: an orthographic camera with the side camera's orientation that keeps the box
#: and both end effectors (those within FOLLOW_REACH of it) in frame (their bounding box plus
#: FOLLOW_MARGIN on each side), at least FOLLOW_MIN_HEIGHT and at most FOLLOW_MAX_HEIGHT high [m]; its centre
#: and zoom are smoothed over FOLLOW_SMOOTH playback seconds, and the panels of a
#: side-by-side video share the zoom, so that equal sizes look equal.
FOLLOW_MIN_HEIGHT = 0.26
FOLLOW_MAX_HEIGHT = 0.9
FOLLOW_MARGIN = 0.04
FOLLOW_SMOOTH = 0.3
FOLLOW_REACH = 0.3       # an end effector farther than this from the box's centre [m] is not followed
FOLLOW_LOWER = 0.12      # the followed bodies sit this share of the view's height below its centre (text on top)
INSET_FRACTION = 0.3     # width of the whole-scene inset / the panel's width (16:9)
#: the force arrows (MuJoCo's contact forces and the external push) have a fixed scale on
#: screen, whatever the zoom: FORCE_PX_PER_N pixels per newton, per 720 px of frame height
FORCE_PX_PER_N = 2.0
PUSH_COLOR = (255, 120, 0)
GAP_COLOR = (210, 0, 0)
GAP_SHOWN = 0.02         # a gap up to this [m] between an end effector and its box side is annotated
VIEWS = ("follow", "side")

MODE_NAMES = {MODES[0]: "free motion", MODES[1]: "impact 1", MODES[2]: "lift",
              MODES[3]: "impact 2", MODES[4]: "done"}
DEFAULT_FPS = 30
DEFAULT_SLOW_FACTOR = 10.0
DEFAULT_SLOW_WINDOW = 0.04  # [s]

_GL_OK: set[str] = set()  # backends for which check_gl succeeded

# --------------------------------------------------------------------------
# OpenGL context


def _backend() -> str:
    return os.environ.get("MUJOCO_GL", "egl").strip().lower()


def _how_to(backend: str, err: object) -> str:
    return (f"cannot create an OpenGL context for offscreen rendering (MUJOCO_GL={backend!r}: {err}); "
            "to render headless install EGL (Debian/Ubuntu: apt-get install libegl1 libopengl0 "
            "libegl-mesa0 libgl1-mesa-dri, or the NVIDIA driver) and set MUJOCO_GL=egl, or install "
            "libosmesa6 and set MUJOCO_GL=osmesa, or use MUJOCO_GL=glfw with a display; "
            "or pass --no-video to skip the videos")


def _context_class(backend: str):
    """The GLContext class of ``backend`` (imported on demand)."""
    try:
        if backend == "egl":
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        elif backend in ("", "glfw", "glx", "enable", "enabled", "on", "true", "1"):
            from mujoco.glfw import GLContext
        elif backend in ("disable", "disabled", "off", "false", "0"):
            raise RenderUnavailable(_how_to(backend, "rendering is disabled"))
        else:
            raise RenderUnavailable(_how_to(backend, "not a valid MUJOCO_GL value (use egl, osmesa or glfw)"))
    except RenderUnavailable:
        raise
    except Exception as e:  # ImportError, AttributeError (PyOpenGL without a library), RuntimeError
        raise RenderUnavailable(_how_to(backend, f"{type(e).__name__}: {e}")) from e
    return GLContext


@contextlib.contextmanager
def _context_class_installed(cls) -> Iterator[None]:
    """Make mujoco.Renderer create its context with ``cls``.

    mujoco binds its GL backend when it is imported; if that happened before
    ``MUJOCO_GL`` was set, the Renderer would use GLFW. The Renderer reads
    ``gl_context.GLContext`` in its constructor, so it is swapped meanwhile.
    """
    gl_context = getattr(sys.modules.get(mujoco.Renderer.__module__), "gl_context", None)
    if gl_context is None:  # another mujoco layout: leave it alone
        yield
        return
    missing = object()
    old = getattr(gl_context, "GLContext", missing)
    gl_context.GLContext = cls
    try:
        yield
    finally:
        if old is missing:
            del gl_context.GLContext
        else:
            gl_context.GLContext = old


def _new_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A mujoco.Renderer on the backend named by MUJOCO_GL; RenderUnavailable if impossible."""
    backend = _backend()
    cls = _context_class(backend)
    try:
        with warnings.catch_warnings(), _context_class_installed(cls):
            warnings.simplefilter("ignore")  # GLFW reports a missing display as warnings
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # mujoco.FatalError, ImportError, RuntimeError from the context
        raise RenderUnavailable(_how_to(backend, f"{type(e).__name__}: {e}")) from e


def check_gl() -> None:
    """Raise :class:`RenderUnavailable` (with how to fix it) if no GL context can be created."""
    backend = _backend()
    if backend in _GL_OK:
        return
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody></mujoco>")
    r = _new_renderer(model, 16, 16)
    try:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        r.update_scene(data)
        r.render()
    except Exception as e:
        raise RenderUnavailable(_how_to(backend, f"{type(e).__name__}: {e}")) from e
    finally:
        r.close()
    _GL_OK.add(backend)


# --------------------------------------------------------------------------
# frame times


def _windows(events: Sequence[float], t0: float, t1: float, half: float) -> list[tuple[float, float]]:
    """Union of [e - half, e + half] over the finite events, clipped to [t0, t1]."""
    iv = sorted((max(t0, e - half), min(t1, e + half)) for e in events
                if math.isfinite(e) and e + half >= t0 and e - half <= t1)
    merged: list[tuple[float, float]] = []
    for a, b in iv:
        if b <= a:
            continue
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    return merged


def _check_timing(fps: float, slow_factor: float, slow_window: float) -> None:
    if not (math.isfinite(fps) and fps > 0):
        raise ParameterError(f"fps = {fps!r} must be > 0")
    if not (math.isfinite(slow_factor) and slow_factor > 0):
        raise ParameterError(f"slow_factor = {slow_factor!r} must be > 0 (1 = no slow motion)")
    if not (math.isfinite(slow_window) and slow_window >= 0):
        raise ParameterError(f"slow_window = {slow_window!r} [s] must be >= 0")


def _times(t0: float, t1: float, events: Sequence[float], fps: float, slow_factor: float,
           slow_window: float) -> tuple[np.ndarray, np.ndarray]:
    """(simulation time of each frame, whether it lies in a slow window)."""
    _check_timing(fps, slow_factor, slow_window)
    win = _windows(events, t0, t1, slow_window) if slow_window > 0 else []
    # breakpoints of the piecewise-linear map simulation time -> playback time
    ts, slow = [t0], []
    for a, b in win:
        if a > ts[-1]:
            ts.append(a)
            slow.append(False)
        ts.append(b)
        slow.append(True)
    if t1 > ts[-1]:
        ts.append(t1)
        slow.append(False)
    ts_a = np.asarray(ts)
    rate = np.where(np.asarray(slow, dtype=bool), slow_factor, 1.0)
    tau = np.concatenate([[0.0], np.cumsum(np.diff(ts_a) * rate)])
    n = int(math.floor(tau[-1] * fps + 1e-9)) + 1
    tau_k = np.arange(n) / fps
    t_k = np.interp(tau_k, tau, ts_a) if len(ts_a) > 1 else np.full(n, t0)
    in_slow = np.zeros(n, dtype=bool)
    for a, b in win:
        in_slow |= (t_k >= a) & (t_k <= b)
    return t_k, in_slow


def frame_times(log: RolloutLog, fps: float = DEFAULT_FPS, slow_factor: float = DEFAULT_SLOW_FACTOR,
                slow_window: float = DEFAULT_SLOW_WINDOW) -> np.ndarray:
    """Simulation times [s] of the video frames of ``log``.

    Frame k is shown at playback time k / fps. Playback runs at real time,
    except within +-slow_window of each (finite) event in ``log.events``,
    where it is slow_factor times slower; overlapping windows merge. With
    W the total length of the windows inside [t_0, t_end], the number of
    frames is ``floor(fps * ((t_end - t_0 - W) + slow_factor * W)) + 1``.
    """
    t = np.asarray(log.t, dtype=float)
    if t.size == 0:
        raise ParameterError("the log is empty: nothing to render")
    return _times(float(t[0]), float(t[-1]), list(log.events.values()), fps, slow_factor, slow_window)[0]


# --------------------------------------------------------------------------
# model set-up and per-frame state


def configure_model(model: mujoco.MjModel, width: int = 640, height: int = 360) -> None:
    """Put the recommended camera pose and contact-visualisation scales into ``model`` (in place)."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side")
    if cam < 0:
        raise ParameterError("the model has no camera named 'side'")
    x = np.asarray(CAMERA["xyaxes"][:3], dtype=float)
    y = np.asarray(CAMERA["xyaxes"][3:], dtype=float)
    x /= np.linalg.norm(x)
    y -= x * (x @ y)
    y /= np.linalg.norm(y)
    mat = np.column_stack([x, y, np.cross(x, y)])
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat.ravel())
    model.cam_mode[cam] = mujoco.mjtCamLight.mjCAMLIGHT_FIXED
    model.cam_pos[cam] = CAMERA["pos"]
    model.cam_quat[cam] = quat
    model.cam_fovy[cam] = CAMERA["fovy"] * max(1.0, (16 / 9) / (width / height))  # the same width shown
    ortho = bool(CAMERA.get("orthographic", False))
    if hasattr(model, "cam_projection"):  # mujoco >= 3.3
        model.cam_projection[cam] = (mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC if ortho
                                     else mujoco.mjtProjection.mjPROJ_PERSPECTIVE)
    elif hasattr(model, "cam_orthographic"):
        model.cam_orthographic[cam] = ortho

    scl = float(model.stat.meansize)
    model.vis.scale.contactwidth = CONTACT_RADIUS / scl
    model.vis.scale.contactheight = CONTACT_HEIGHT / scl
    model.vis.scale.forcewidth = FORCE_WIDTH / scl
    model.vis.map.force = FORCE_LENGTH * float(model.stat.meanmass)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(width))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(height))
    box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
    if box >= 0:
        mat_id = model.geom_matid[box]
        if mat_id >= 0:
            model.mat_rgba[mat_id, 3] = BOX_ALPHA
        else:
            model.geom_rgba[box, 3] = BOX_ALPHA


def _scene_option() -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True
    opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = True
    opt.flags[mujoco.mjtVisFlag.mjVIS_TRANSPARENT] = False
    return opt


class _LogPlayer:
    """Sets an MjData to the state of a log at arbitrary times (linear interpolation)."""

    def __init__(self, log: RolloutLog, model: mujoco.MjModel):
        self.log = log
        self.t = np.asarray(log.t, dtype=float)
        if self.t.size == 0:
            raise ParameterError("the log is empty: nothing to render")
        n = self.t.size
        self.q = np.asarray(log.q, dtype=float)
        if self.q.shape != (n, 7):
            raise ParameterError(f"log.q has shape {self.q.shape}, expected ({n}, 7)")
        qd = np.asarray(getattr(log, "qd", np.empty(0)), dtype=float)
        u = np.asarray(getattr(log, "u", np.empty(0)), dtype=float)
        self.qd = np.nan_to_num(qd) if qd.shape == (n, 7) else None
        self.u = np.nan_to_num(u) if u.shape == (n, 4) else None
        mode = np.asarray(getattr(log, "mode", np.empty(0)))
        self.mode = mode if mode.shape == (n, 2) else None
        self.qadr, self.dadr = qpos_adr(model), dof_adr(model)
        self.act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
                             for a in ACTUATOR_NAMES])
        self.last_q = None

    def index(self, t: float) -> tuple[int, float]:
        n = self.t.size
        if n == 1 or t <= self.t[0]:
            return 0, 0.0
        if t >= self.t[-1]:
            return n - 1, 0.0
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        dt = self.t[i + 1] - self.t[i]
        return i, float((t - self.t[i]) / dt) if dt > 0 else 0.0

    def apply(self, t: float, data: mujoco.MjData) -> tuple[int, int] | None:
        """Set data's state to time t; returns the mode at t (or None)."""
        i, w = self.index(t)
        j = min(i + 1, self.t.size - 1)
        q = (1 - w) * self.q[i] + w * self.q[j]
        if not np.all(np.isfinite(q)):
            q = self.last_q if self.last_q is not None else np.nan_to_num(q)
        self.last_q = q
        data.qpos[self.qadr] = q
        data.qvel[:] = 0.0
        if self.qd is not None:
            data.qvel[self.dadr] = (1 - w) * self.qd[i] + w * self.qd[j]
        data.ctrl[:] = 0.0
        if self.u is not None and np.all(self.act >= 0):
            data.ctrl[self.act] = self.u[i]
        return None if self.mode is None else (int(self.mode[i, 0]), int(self.mode[i, 1]))


# --------------------------------------------------------------------------
# the follow view, the whole-scene inset and the 2-D annotations (orthographic: exact pixels)


def _camera_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The side camera's x (right), y (up) and z (backwards) axes in the world."""
    x = np.asarray(CAMERA["xyaxes"][:3], dtype=float)
    y = np.asarray(CAMERA["xyaxes"][3:], dtype=float)
    x /= np.linalg.norm(x)
    y -= x * (x @ y)
    y /= np.linalg.norm(y)
    return x, y, np.cross(x, y)


class _Proj:
    """World (x, y=0, z) -> pixel of an orthographic view of the side camera's orientation."""

    def __init__(self, center: np.ndarray, fovy: float, width: int, height: int):
        self.c, self.fovy, self.w, self.h = np.asarray(center, float), float(fovy), width, height
        self.ax, self.ay, _ = _camera_axes()

    @property
    def px_per_m(self) -> float:
        return self.h / self.fovy

    def __call__(self, x: float, z: float) -> tuple[float, float]:
        d = np.array([x, 0.0, z]) - self.c
        return (self.w / 2 + (d @ self.ax) * self.px_per_m, self.h / 2 - (d @ self.ay) * self.px_per_m)


def _q_at(log: RolloutLog, t_k: np.ndarray) -> np.ndarray:
    """q of ``log`` at the times t_k (linear interpolation, held at the ends; NaN samples skipped)."""
    t = np.asarray(log.t, float)
    q = np.asarray(log.q, float)
    out = np.empty((t_k.size, q.shape[1]))
    for j in range(q.shape[1]):
        ok = np.isfinite(q[:, j])
        out[:, j] = np.interp(t_k, t[ok], q[ok, j]) if ok.any() else 0.0
    return out


def _smooth(y: np.ndarray, n: int, envelope: bool = False) -> np.ndarray:
    """A moving average over n frames (after a moving maximum over n frames if ``envelope``)."""
    if n <= 1 or y.size < 2:
        return y
    pad = np.pad(y, (n // 2, n - 1 - n // 2), mode="edge")
    if envelope:
        y = np.lib.stride_tricks.sliding_window_view(pad, n).max(axis=1)
        pad = np.pad(y, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(pad, np.ones(n) / n, mode="valid")


def _follow_track(logs: Sequence[RolloutLog], params: Params, t_k: np.ndarray, aspect: float,
                  fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Per panel and frame the follow view's centre (x, z) [m], shape (P, F, 2), and per frame its
    height [m], shape (F,) (shared by the panels)."""
    mp = params.model
    r = mp.ee_radius
    centers, heights = [], []
    for lg in logs:
        q = _q_at(lg, np.clip(t_k, float(lg.t[0]), float(lg.t[-1])))
        xb, yb, th = q[:, 0], q[:, 1], q[:, 2]
        c, s = np.cos(th), np.sin(th)
        xs, zs = [], []
        for sx in (-0.5, 0.5):
            for sy in (-0.5, 0.5):
                xs.append(xb + c * sx * mp.w_b - s * sy * mp.h_b)
                zs.append(yb + s * sx * mp.w_b + c * sy * mp.h_b)
        # the spheres (their tips (x_j, y_j) face the box, their centres lie r outside it), while
        # within FOLLOW_REACH of the box's centre: an end effector that leaves goes out of view
        for xj, zj, sx in ((q[:, 3], q[:, 4], -1.0), (q[:, 5], q[:, 6], 1.0)):
            near = np.maximum(np.abs(xj - xb), np.abs(zj - yb)) <= FOLLOW_REACH
            xs += [np.where(near, xj + sx * 2 * r, xb), np.where(near, xj, xb)]
            zs += [np.where(near, zj - r, yb), np.where(near, zj + r, yb)]
        x0, x1 = np.min(xs, axis=0) - FOLLOW_MARGIN, np.max(xs, axis=0) + FOLLOW_MARGIN
        z0, z1 = np.min(zs, axis=0) - FOLLOW_MARGIN, np.max(zs, axis=0) + FOLLOW_MARGIN
        h = np.maximum(z1 - z0, (x1 - x0) / aspect) / (1 - 2 * FOLLOW_LOWER)
        centers.append(np.column_stack([(x0 + x1) / 2, (z0 + z1) / 2]))
        heights.append(h)
    n = max(1, int(round(FOLLOW_SMOOTH * fps)))
    h = _smooth(np.clip(np.max(heights, axis=0), FOLLOW_MIN_HEIGHT, FOLLOW_MAX_HEIGHT), n, envelope=True)
    cen = np.stack([np.column_stack([_smooth(cp[:, 0], n), _smooth(cp[:, 1], n) + FOLLOW_LOWER * h])
                    for cp in centers])
    return cen, h


def _pushes(log: RolloutLog) -> list[tuple[float, float, np.ndarray]]:
    """The constant pieces (t_start, t_end, (7,) force) of the external disturbance (``meta["disturbance"]``)."""
    out = []
    for piece in (log.meta or {}).get("disturbance", []) or []:
        try:
            t0, t1, *f = (float(v) for v in piece)
        except (TypeError, ValueError):
            continue
        if len(f) == 7:
            out.append((t0, t1, np.asarray(f)))
    return out


def _push_at(pushes, t: float) -> np.ndarray | None:
    for t0, t1, f in pushes:
        if t0 <= t < t1:
            return f
    return None


def _arrow(draw, p0, p1, color, width: int) -> None:
    """An arrow from pixel p0 to p1 with a filled head."""
    (x0, y0), (x1, y1) = p0, p1
    d = math.hypot(x1 - x0, y1 - y0)
    if d < 1:
        return
    ux, uy = (x1 - x0) / d, (y1 - y0) / d
    head = min(d, 4.0 * width)
    bx, by = x1 - ux * head, y1 - uy * head
    draw.line((x0, y0, bx, by), fill=color, width=width)
    hw = 1.6 * width
    draw.polygon([(x1, y1), (bx - uy * hw, by + ux * hw), (bx + uy * hw, by - ux * hw)], fill=color)


def _text(draw, xy, text: str, font, color=(0, 0, 0), anchor: str = "la") -> None:
    bbox = draw.textbbox(xy, text, font=font, anchor=anchor)
    draw.rectangle((bbox[0] - 3, bbox[1] - 2, bbox[2] + 3, bbox[3] + 2), fill=(255, 255, 255))
    draw.text(xy, text, fill=color, font=font, anchor=anchor)


def _gaps(log: RolloutLog, params: Params, t: float, q: np.ndarray) -> list[tuple[int, float]]:
    """(end effector 0/1, gap [m]) of the end effectors that stand short of their box side at t
    (level with it, 0 < -delta <= GAP_SHOWN), in a run that never completed the grasp."""
    if math.isfinite(log.events.get("grasp_complete", math.nan)):
        return []
    from impact_lfd.kinematics import ee_alongside

    i = int(np.clip(np.searchsorted(log.t, t, side="right") - 1, 0, len(log.t) - 1))
    along = ee_alongside(q, params.model)
    out = []
    for j in range(2):
        gap = -float(log.delta[i, j])
        if along[j] and 0.0 < gap <= GAP_SHOWN:
            out.append((j, gap))
    return out


def _annotate(img: np.ndarray, proj: _Proj, log: RolloutLog, params: Params, t: float, q: np.ndarray,
              pushes, height: int, legend: bool) -> tuple[np.ndarray, list[str]]:
    """Draw the external push, the gaps of an end effector that stopped short and the force scale.

    Returns the image and the overlay lines to add (the gaps, in mm)."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return img, []
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    size = max(10, height // 36)
    font = _font(size)
    px_n = FORCE_PX_PER_N * height / 720
    lines: list[str] = []
    f = _push_at(pushes, t)
    if f is not None:
        # the push on the box, from its centre; pushes on the end effectors, from their tips
        for (x, z), (fx, fz), what in (((q[0], q[1]), f[0:2], "on the box"),
                                       ((q[3], q[4]), f[3:5], "on EE 1"),
                                       ((q[5], q[6]), f[5:7], "on EE 2")):
            mag = math.hypot(fx, fz)
            if mag > 0:
                p0 = proj(x, z)
                p1 = (p0[0] + fx * px_n, p0[1] - fz * px_n)
                _arrow(d, p0, p1, PUSH_COLOR, max(3, height // 150))
                box = what == "on the box"
                _text(d, (p1[0], p1[1] + (-size if box else 2 * size)), f"external force {mag:.0f} N {what}",
                      font, PUSH_COLOR, anchor="mb" if box else "mt")
    for j, gap in _gaps(log, params, t, q):
        x, z = (q[3], q[4]) if j == 0 else (q[5], q[6])
        xs = x + gap if j == 0 else x - gap     # the box side at this end effector's height
        a, b = proj(x, z), proj(xs, z)
        tick = max(6, height // 60)
        for p in (a, b):
            d.line((p[0], p[1] - tick, p[0], p[1] + tick), fill=GAP_COLOR, width=2)
        d.line((a[0], a[1], b[0], b[1]), fill=GAP_COLOR, width=2)
        _text(d, ((a[0] + b[0]) / 2, a[1] - 2 * tick), f"gap {gap * 1e3:.1f} mm", font, GAP_COLOR, anchor="mb")
        lines.append(f"EE {j + 1} short of the box by {gap * 1e3:.1f} mm")
    if legend:
        n_ref = 20.0
        small = _font(max(9, height // 45))
        x0, y0 = size // 2 + 3, img.shape[0] - size
        L = n_ref * px_n
        d.rectangle((x0 - 3, y0 - 8, x0 + L + 3, y0 + 8), fill=(255, 255, 255))
        _arrow(d, (x0, y0), (x0 + L, y0), (0, 0, 0), max(2, height // 240))
        _text(d, (x0 + L + 8, y0), f"= {n_ref:.0f} N (contact forces: magenta, external: orange)", small,
              anchor="lm")
    return np.asarray(im), lines


def _inset(img: np.ndarray, small: np.ndarray, rect: tuple[float, float, float, float] | None) -> np.ndarray:
    """Paste the whole-scene view ``small`` at the bottom right of ``img``, the zoomed region framed."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return img
    s = Image.fromarray(small)
    d = ImageDraw.Draw(s)
    if rect is not None:
        d.rectangle(rect, outline=(220, 0, 0), width=2)
    d.rectangle((0, 0, s.width - 1, s.height - 1), outline=(40, 40, 40), width=2)
    im = Image.fromarray(img)
    im.paste(s, (im.width - s.width - 6, im.height - s.height - 6))
    return np.asarray(im)


# --------------------------------------------------------------------------
# text overlay (PIL, which mediapy depends on; skipped if unavailable)

_FONT_CACHE: dict[int, object] = {}


def _font(size: int):
    if size not in _FONT_CACHE:
        from PIL import ImageFont

        try:
            _FONT_CACHE[size] = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1
            _FONT_CACHE[size] = ImageFont.load_default()
    return _FONT_CACHE[size]


def _overlay(img: np.ndarray, lines: Sequence[str], height: int) -> np.ndarray:
    """Draw ``lines`` of text, one under the other, at the top left of ``img``."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return img
    size = max(10, height // 32)
    font = _font(size)
    im = Image.fromarray(img)
    draw = ImageDraw.Draw(im)
    pad = size // 2
    y = pad
    for text in lines:
        bbox = draw.textbbox((pad, y), text, font=font)
        draw.rectangle((bbox[0] - 3, bbox[1] - 2, bbox[2] + 3, bbox[3] + 2), fill=(255, 255, 255))
        draw.text((pad, y), text, fill=(0, 0, 0), font=font)
        y = bbox[3] + pad
    return np.asarray(im)


def _status(t: float, mode: tuple[int, int] | None, slow: bool, slow_factor: float) -> str:
    s = f"t = {t:6.3f} s"
    if mode is not None:
        s += f"   mode ({mode[0]},{mode[1]}) {MODE_NAMES.get(mode, '')}".rstrip()
    if slow and slow_factor != 1:
        s += f"   x{slow_factor:g} slower"
    return s


# --------------------------------------------------------------------------
# strip chart (matplotlib Agg, drawn once per log; a cursor per frame) and the SUCCESS / FAIL badge

CHART_FRACTION = 0.25   # share of the frame height the strip chart takes


def _chart_height(height: int) -> int:
    return max(16, int(round(height * CHART_FRACTION / 2)) * 2)


def _chart_image(log: RolloutLog, series: dict | None, width: int, height: int, t0: float, t1: float):
    """The strip chart of ``log`` (||u|| and the given ``series``, events marked) as (H, W, 3) uint8,
    and the function that maps a time to its pixel column."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from impact_lfd.figstyle import EVENT_COLORS, EVENT_LABELS

    t1 = t1 if t1 > t0 else t0 + 1e-3
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0.075, 0.2, 0.85, 0.72))  # room for both y labels in a 640 px panel
    t = np.asarray(log.t, float)
    u = np.linalg.norm(np.nan_to_num(np.asarray(log.u, float)), axis=1) if np.asarray(log.u).ndim == 2 else None
    if u is not None:
        ax.plot(t, u, color="tab:red", lw=1.2, label="||u|| [N]")
        ax.set_ylabel("||u|| [N]", fontsize=7, color="tab:red")
    ax2 = ax.twinx()
    for k, (name, y) in enumerate((series or {}).items()):
        y = np.asarray(y, float)
        if y.shape == t.shape:
            ax2.plot(t, y, color=("tab:blue", "tab:green")[k % 2], lw=1.2, label=name)
            ax2.set_ylabel(name, fontsize=7, color="tab:blue")
    last, level = -math.inf, 0
    for e, te in sorted(((e, te) for e, te in log.events.items() if te is not None and math.isfinite(te)),
                        key=lambda kv: kv[1]):
        ax.axvline(te, color=EVENT_COLORS.get(e, "0.4"), lw=1.0, ls="--")
        level = level + 1 if te - last < 0.15 * (t1 - t0) else 0   # close events: labels stacked
        last = te
        ax.text(te, 0.96 - 0.17 * (level % 4), " " + EVENT_LABELS.get(e, e), transform=ax.get_xaxis_transform(),
                fontsize=6, color=EVENT_COLORS.get(e, "0.4"), ha="left", va="top",
                bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5, "alpha": 0.8})
    ax.set_xlim(t0, t1)
    ax.tick_params(labelsize=6)
    ax2.tick_params(labelsize=6)
    ax.set_xlabel("t [s]", fontsize=7, labelpad=0)
    canvas.draw()
    img = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    x0, x1 = ax.transData.transform([(t0, 0), (t1, 0)])[:, 0]
    return img, (lambda tt: int(round(x0 + (x1 - x0) * (tt - t0) / (t1 - t0 or 1.0))))


def _with_chart(scene: np.ndarray, chart: tuple, t: float) -> np.ndarray:
    img, col = chart
    c = img.copy()
    x = min(max(col(t), 0), c.shape[1] - 2)
    c[:, x:x + 2] = (0, 0, 0)
    return np.concatenate([scene, c], axis=0)


def _badge(img: np.ndarray, log: RolloutLog, height: int) -> np.ndarray:
    """SUCCESS (green) or FAIL (red, with the reason) at the top right of ``img``."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        return img
    ok = bool(log.success)
    text = "SUCCESS" if ok else "FAIL"
    font = _font(max(10, height // 22))
    im = Image.fromarray(img)
    d = ImageDraw.Draw(im)
    w = d.textbbox((0, 0), text, font=font, anchor="rt")
    x, y = img.shape[1] - 14, 12
    d.rectangle((x + w[0] - 8, y + w[1] - 6, x + w[2] + 8, y + w[3] + 6),
                fill=(30, 150, 30) if ok else (200, 30, 30))
    d.text((x, y), text, fill=(255, 255, 255), font=font, anchor="rt")
    return np.asarray(im)


# --------------------------------------------------------------------------
# rendering


def _check_size(width: int, height: int) -> None:
    for name, v in (("width", width), ("height", height)):
        if int(v) != v or v < 16 or v % 2:
            raise ParameterError(f"{name} = {v!r} must be an even integer >= 16 (H.264 needs even sizes)")


def _iter_panels(logs: Sequence[RolloutLog], params: Params | None, labels: Sequence[str] | None, *,
                 width: int, height: int, fps: float, slow_factor: float, slow_window: float,
                 overlay: bool, shadows: bool, chart: bool | None = None,
                 series: Sequence[dict | None] | None = None, view: str = "follow",
                 inset: bool = True) -> Iterator[np.ndarray]:
    """Frames (H, n*W, 3) of the logs side by side on a common time axis.

    ``view``: ``"follow"`` (a camera that frames the box and both end effectors, see
    :data:`FOLLOW_MIN_HEIGHT`, with the whole scene as an inset at the bottom right if
    ``inset``) or ``"side"`` (the whole scene). ``chart`` (default: ``overlay``) puts a strip
    chart under each scene (the bottom :data:`CHART_FRACTION` of the panel): ||u||, the panel's
    ``series`` ({label: values at log.t}, e.g. the velocity-error norm) and the events, with a
    cursor at the frame's time; ``overlay`` also draws the SUCCESS / FAIL badge, the external
    push (orange arrows), the gap of an end effector that stopped short of the box (in mm) and
    the force scale (:data:`FORCE_PX_PER_N`)."""
    _check_size(width, height)
    if view not in VIEWS:
        raise ParameterError(f"view = {view!r}: use one of {list(VIEWS)}")
    if not logs:
        raise ParameterError("no logs to render")
    for lg in logs:
        if np.asarray(lg.t).size == 0:
            raise ParameterError("a log is empty: nothing to render")
    params = params or Params()
    t0 = min(float(lg.t[0]) for lg in logs)
    t1 = max(float(lg.t[-1]) for lg in logs)
    events = [e for lg in logs for e in lg.events.values()]
    t_k, slow_k = _times(t0, t1, events, fps, slow_factor, slow_window)

    chart = overlay if chart is None else chart
    scene_h = height - _chart_height(height) if chart else height
    charts = ([_chart_image(lg, None if series is None else series[k], width, height - scene_h, t0, t1)
               for k, lg in enumerate(logs)] if chart else None)
    model = build_model(params)
    configure_model(model, width, scene_h)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side")
    side_fovy = float(model.cam_fovy[cam])
    data = mujoco.MjData(model)
    players = [_LogPlayer(lg, model) for lg in logs]
    pushes = [_pushes(lg) for lg in logs]
    follow = view == "follow"
    opt = _scene_option()
    meanmass, meansize = float(model.stat.meanmass), float(model.stat.meansize)
    if follow:
        centers, fovys = _follow_track(logs, params, t_k, width / scene_h, fps)
    _, _, zaxis = _camera_axes()
    k_end = [max(0, int(np.searchsorted(t_k, float(lg.t[-1]), side="right")) - 1) for lg in logs]
    iw = min(width - 12, max(96, int(round(width * INSET_FRACTION / 2)) * 2))
    ih = max(16, int(round(iw * 9 / 16 / 2)) * 2)
    use_inset = follow and inset and ih < scene_h - 12
    plain = mujoco.MjvOption()  # the inset: no contact markers
    renderer = _new_renderer(model, width, scene_h)
    small = _new_renderer(model, iw, ih) if use_inset else None
    for r in (renderer, small):
        if r is not None:
            r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = bool(shadows)  # shadows: ~4x slower on llvmpipe
    try:
        for k, (t, slow) in enumerate(zip(t_k, slow_k, strict=True)):
            panels = []
            for p, player in enumerate(players):
                mode = player.apply(float(t), data)
                mujoco.mj_forward(model, data)
                side_center = data.cam_xpos[cam].copy()
                thumb = None
                if use_inset:
                    model.cam_fovy[cam] = CAMERA["fovy"]
                    small.update_scene(data, camera="side", scene_option=plain)
                    thumb = small.render()
                if follow:
                    kk = min(k, k_end[p])  # a log that has ended holds its last frame, the view too
                    c = np.array([centers[p, kk, 0], 0.0, centers[p, kk, 1]])
                    fovy = float(fovys[kk])
                    data.cam_xpos[cam] = c + zaxis * float(np.linalg.norm(CAMERA["pos"]))
                else:
                    fovy = side_fovy
                    c = side_center + zaxis * (-side_center[1] / zaxis[1])
                model.cam_fovy[cam] = fovy
                m_px = fovy / scene_h * height / 720      # metres per pixel of this view, per 720 px
                model.vis.map.force = FORCE_PX_PER_N * m_px * meanmass  # FORCE_PX_PER_N px per newton
                model.vis.scale.contactwidth = CONTACT_PX[0] * m_px / meansize
                model.vis.scale.contactheight = CONTACT_PX[1] * m_px / meansize
                model.vis.scale.forcewidth = CONTACT_PX[2] * m_px / meansize
                renderer.update_scene(data, camera="side", scene_option=opt)
                img = renderer.render()
                t_shown = min(float(t), float(player.t[-1]))
                if overlay:
                    proj = _Proj(c, fovy, width, scene_h)
                    img, extra = _annotate(img, proj, player.log, params, t_shown, player.last_q,
                                           pushes[p], height, legend=True)
                    lines = [] if labels is None else [str(labels[p])]
                    lines.append(_status(t_shown, mode, bool(slow), slow_factor))
                    if not player.log.success and player.log.failure:
                        f = f"failed: {player.log.failure}"
                        lines.append(f if len(f) <= width // 14 else f[:width // 14 - 3] + "...")
                    img = _badge(_overlay(img, lines + extra, height), player.log, height)
                if thumb is not None:
                    rect = None
                    if follow:
                        sp = _Proj(side_center + zaxis * (-side_center[1] / zaxis[1]), CAMERA["fovy"], iw, ih)
                        hw, hh = fovy * width / scene_h / 2, fovy / 2
                        (ax_, ay_), (bx_, by_) = sp(c[0] - hw, c[2] + hh), sp(c[0] + hw, c[2] - hh)
                        rect = (ax_, ay_, bx_, by_)
                    img = _inset(img, thumb, rect)
                if charts is not None:
                    img = _with_chart(img, charts[p], t_shown)
                panels.append(img)
            yield panels[0] if len(panels) == 1 else np.concatenate(panels, axis=1)
    finally:
        renderer.close()
        if small is not None:
            small.close()


def render_frames(log: RolloutLog, params: Params | None = None, *, width: int = 1280, height: int = 720,
                  fps: float = DEFAULT_FPS, slow_factor: float = DEFAULT_SLOW_FACTOR,
                  slow_window: float = DEFAULT_SLOW_WINDOW, overlay: bool = True,
                  label: str | None = None, shadows: bool = False, chart: bool | None = None,
                  series: dict | None = None, view: str = "follow", inset: bool = True) -> np.ndarray:
    """Render ``log`` to frames, shape (F, height, width, 3) uint8, F = len(frame_times(...)).

    ``overlay`` draws the time, the mode and the slow-motion factor (and
    ``label``) at the top left; ``shadows`` turns MuJoCo's shadows on (about
    4x slower with software OpenGL); ``view`` and ``inset``: see :func:`_iter_panels`
    (``view="side"`` is the whole scene).

    Raises:
        RenderUnavailable: no OpenGL context (see :func:`check_gl`).
    """
    it = _iter_panels([log], params, None if label is None else [label], width=width, height=height,
                      fps=fps, slow_factor=slow_factor, slow_window=slow_window, overlay=overlay,
                      shadows=shadows, chart=chart, series=None if series is None else [series],
                      view=view, inset=inset)
    return np.stack(list(it)).astype(np.uint8, copy=False)


def _set_ffmpeg() -> None:
    import imageio_ffmpeg
    import mediapy

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def _prepare_path(path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def read_video(path) -> np.ndarray:
    """Decode an MP4 to frames (F, H, W, 3) uint8 with imageio-ffmpeg's ffmpeg.

    (``mediapy.read_video`` 1.2.7 passes ``-vsync``, which ffmpeg >= 9 -- the
    one imageio-ffmpeg 0.8 ships -- rejects; google/mediapy PR #88.)
    """
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    frames = [np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in gen]
    return np.stack(frames) if frames else np.zeros((0, h, w, 3), np.uint8)


def write_video(path, frames, fps: float = DEFAULT_FPS) -> Path:
    """Write frames (F, H, W, 3) uint8 (or an iterable of (H, W, 3)) to an H.264 MP4 with mediapy."""
    import mediapy

    _set_ffmpeg()
    if isinstance(frames, np.ndarray):
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.shape[0] == 0:
            raise ParameterError(f"frames has shape {frames.shape}, expected (F > 0, H, W, 3)")
        path = _prepare_path(path)
        mediapy.write_video(path, frames, fps=fps)
        return path
    it = iter(frames)
    first = next(it, None)  # renders the first frame (raises RenderUnavailable before any file is made)
    if first is None:
        raise ParameterError("no frames to write")
    path = _prepare_path(path)
    with mediapy.VideoWriter(path, shape=first.shape[:2], fps=fps) as w:
        w.add_image(first)
        for f in it:
            w.add_image(f)
    return path


_RENDER_KW = {"width": 1280, "height": 720, "chart": None, "series": None, "slow_factor": DEFAULT_SLOW_FACTOR,
              "slow_window": DEFAULT_SLOW_WINDOW, "overlay": True, "shadows": False, "view": "follow",
              "inset": True}


def _defaults(kw: dict) -> dict:
    bad = sorted(set(kw) - set(_RENDER_KW))
    if bad:
        raise ParameterError(f"unknown rendering option(s) {bad}; valid: {sorted(_RENDER_KW)}")
    return {**_RENDER_KW, **kw}


def render_rollout(log: RolloutLog, params: Params | None, path, *, fps: float = DEFAULT_FPS,
                   **kw) -> Path:
    """Render ``log`` and write it to the MP4 ``path`` (frames are streamed); returns the path.

    ``kw``: width, height, slow_factor, slow_window, overlay, label, shadows, chart, series,
    view, inset (see :func:`render_frames`).
    """
    label = kw.pop("label", None)
    kw = _defaults(kw)
    if kw["series"] is not None:
        kw["series"] = [kw["series"]]
    frames = _iter_panels([log], params, None if label is None else [label], fps=fps, **kw)
    return write_video(path, frames, fps)


def render_side_by_side(logs: Sequence[RolloutLog], labels: Sequence[str], params: Params | None, path, *,
                        fps: float = DEFAULT_FPS, **kw) -> Path:
    """Render several rollouts side by side (one panel each) on a common time axis into ``path``.

    The time axis spans all logs; slow motion applies around the events of
    any log; a log that ends earlier holds its last frame. Each panel is
    width x height (default: 1280 / len(logs) x 720, so that two panels make a 1280 x 720 frame) and
    carries its label; ``series``: one {label: values} per log for its strip chart.
    """
    if len(labels) != len(logs):
        raise ParameterError(f"{len(logs)} logs but {len(labels)} labels")
    kw = {"width": 1280 // max(1, len(logs)) // 2 * 2, **kw}
    frames = _iter_panels(list(logs), params, list(labels), fps=fps, **_defaults(kw))
    return write_video(path, frames, fps)
