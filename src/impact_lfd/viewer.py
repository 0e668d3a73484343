"""Interactive replay of a saved run in MuJoCo's passive viewer (``impact-lfd view``).

The replay sets MuJoCo's state from the log at a playback time and runs
``mj_forward`` (:func:`replay_frame`, the same per-frame state as the videos
of :mod:`impact_lfd.render`), so the contacts and their forces exist and are
drawn (``mjVIS_CONTACTPOINT``, ``mjVIS_CONTACTFORCE``). The forces shown are
MuJoCo's contact model at the logged state (also for logs of the ODE plant).

Keys (besides the viewer's own):

==========  ==========================================================
space       pause / resume
``-``       half the playback rate (slow motion; down to 1/1024)
``=``       double the playback rate (up to 4x real time)
backspace   restart from the beginning
right/left  one log sample forward / back (while paused)
==========  ==========================================================

The replay loops at the end of the log. :class:`Replay` holds the playback
clock and the key handling and needs no viewer (it is tested headless);
:func:`view` opens the viewer and raises :class:`~impact_lfd.errors.InputError`
in one line when there is no display.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import warnings
from pathlib import Path

import mujoco
import numpy as np

from impact_lfd.errors import DataFileError, InputError
from impact_lfd.log import RolloutLog, load_rollouts
from impact_lfd.params import Params

__all__ = ["KEYS", "Replay", "display_available", "load_run", "no_display_message", "replay_frame", "view"]

# GLFW key codes (what the viewer's key callback receives)
KEY_SPACE, KEY_MINUS, KEY_EQUAL, KEY_BACKSPACE, KEY_RIGHT, KEY_LEFT = 32, 45, 61, 259, 262, 263
#: key -> what it does, for the help text
KEYS = {"space": "pause / resume", "-": "half the playback rate", "=": "double the playback rate",
        "backspace": "restart", "right / left": "one sample forward / back (paused)"}
MIN_RATE, MAX_RATE = 1.0 / 1024.0, 4.0
#: seconds to wait for the viewer window before giving up
LAUNCH_TIMEOUT_S = 30.0


def load_run(path, index: int = 0) -> tuple[RolloutLog, Params]:
    """Rollout ``index`` of a run (``impact-lfd execute``) or demonstrations file, and its parameters."""
    last: DataFileError | None = None
    for kind in ("execution", "demonstrations"):
        try:
            logs, header = load_rollouts(path, kind=kind)
            break
        except DataFileError as e:
            if "holds a" not in e.problem:
                raise
            last = e
    else:
        raise DataFileError(path, f"{last.problem if last else 'unreadable'}; 'view' replays the .npz of "
                                  "'impact-lfd execute' or 'impact-lfd demos'")
    if not 0 <= index < len(logs):
        raise InputError(f"{path} holds {len(logs)} rollout(s); --index must be in 0..{len(logs) - 1}, "
                         f"got {index}")
    p = header.get("params")
    params = Params.from_dict(p) if isinstance(p, dict) and p else Params()
    return logs[index], params


def replay_frame(model: mujoco.MjModel, data: mujoco.MjData, player, t: float) -> tuple[int, int] | None:
    """Set ``data`` to the log's state at time ``t`` (linear interpolation) and run ``mj_forward``.

    ``player`` is the :class:`impact_lfd.render._LogPlayer` of the log on
    ``model``. Returns the logged mode (i, k) at ``t`` (None if not logged).
    """
    mode = player.apply(float(t), data)
    mujoco.mj_forward(model, data)
    return mode


class Replay:
    """Playback clock of one log on ``model`` / ``data``: pause, rate, looping, the key callback.

    Args:
        log: the run.
        model: a model of the log's parameters (:func:`impact_lfd.model.build_model`).
        data: an MjData of ``model`` that each :meth:`frame` overwrites.
        rate: playback rate (1 = real time).
    """

    def __init__(self, log: RolloutLog, model: mujoco.MjModel, data: mujoco.MjData, rate: float = 1.0):
        from impact_lfd.render import _LogPlayer

        self.model, self.data = model, data
        self.player = _LogPlayer(log, model)
        self.t0, self.t1 = float(self.player.t[0]), float(self.player.t[-1])
        self.t = self.t0
        self.rate = float(np.clip(rate, MIN_RATE, MAX_RATE))
        self.paused = False
        self.mode: tuple[int, int] | None = None
        self._lock = threading.Lock()

    def advance(self, wall_dt: float) -> float:
        """Move the playback time by ``wall_dt`` seconds of wall time (unless paused); loops at the end."""
        with self._lock:
            if not self.paused:
                self.t += max(0.0, float(wall_dt)) * self.rate
                if self.t > self.t1:
                    span = self.t1 - self.t0
                    self.t = self.t0 + ((self.t - self.t0) % span if span > 0 else 0.0)
            return self.t

    def frame(self) -> tuple[int, int] | None:
        """Set the data to the current playback time (:func:`replay_frame`); returns the mode."""
        self.mode = replay_frame(self.model, self.data, self.player, self.t)
        return self.mode

    def key(self, keycode: int) -> None:
        """The viewer's key callback (see the module docstring)."""
        with self._lock:
            if keycode == KEY_SPACE:
                self.paused = not self.paused
            elif keycode == KEY_MINUS:
                self.rate = max(MIN_RATE, self.rate / 2.0)
            elif keycode == KEY_EQUAL:
                self.rate = min(MAX_RATE, self.rate * 2.0)
            elif keycode == KEY_BACKSPACE:
                self.t = self.t0
            elif keycode in (KEY_RIGHT, KEY_LEFT) and self.paused:
                i, _ = self.player.index(self.t)
                i = min(i + 1, self.player.t.size - 1) if keycode == KEY_RIGHT else max(i - 1, 0)
                self.t = float(self.player.t[i])

    def status(self) -> str:
        """One line: time, mode, rate, paused."""
        from impact_lfd.render import MODE_NAMES

        s = f"t = {self.t:.3f} s"
        if self.mode is not None:
            s += f"  mode ({self.mode[0]},{self.mode[1]}) {MODE_NAMES.get(self.mode, '')}"
        s += f"  x{self.rate:g}" + ("  PAUSED" if self.paused else "")
        return s


def display_available(environ=None) -> bool:
    """Is there a display to open a window on? (Linux: DISPLAY or WAYLAND_DISPLAY set.)"""
    env = os.environ if environ is None else environ
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"))


def no_display_message(reason: str = "no display (DISPLAY and WAYLAND_DISPLAY are unset)") -> str:
    """The one-line answer of ``view`` without a display."""
    return (f"cannot open the MuJoCo viewer: {reason}; watch the videos instead: 'impact-lfd reproduce' "
            "writes MP4s to OUT/videos, or render this run with "
            "impact_lfd.render.render_rollout(log, params, 'run.mp4')")


def _launch(model, data, key_callback):
    """``mujoco.viewer.launch_passive`` with the failures that would hang or crash turned into InputError."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pyglfw reports GLFW errors as warnings
            import glfw
            import mujoco.viewer

            if not glfw.init():  # the viewer thread would raise and launch_passive wait forever
                raise InputError(no_display_message("GLFW cannot be initialised"))
    except InputError:
        raise
    except Exception as e:  # ImportError (glfw), RuntimeError (no GLFW library)
        raise InputError(no_display_message(f"{type(e).__name__}: {e}")) from None
    box: dict = {}

    def run():
        try:
            box["handle"] = mujoco.viewer.launch_passive(model, data, key_callback=key_callback)
        except Exception as e:  # noqa: BLE001 - reported below
            box["error"] = e

    th = threading.Thread(target=run, daemon=True)
    th.start()
    th.join(LAUNCH_TIMEOUT_S)
    if "handle" not in box:
        e = box.get("error")
        why = f"{type(e).__name__}: {e}" if e else f"no window after {LAUNCH_TIMEOUT_S:.0f} s"
        raise InputError(no_display_message(f"the viewer did not start ({why})"))
    return box["handle"]


def view(path, index: int = 0, rate: float = 1.0, environ=None) -> None:
    """Replay rollout ``index`` of ``path`` in MuJoCo's passive viewer until the window is closed.

    Raises:
        InputError: no display, or the viewer cannot start (one line, pointing to the videos).
        DataFileError: ``path`` is not a run or demonstrations file.
    """
    from impact_lfd.model import build_model
    from impact_lfd.render import configure_model

    log, params = load_run(Path(path), index)          # a bad file is reported first, display or not
    if not display_available(environ):
        raise InputError(no_display_message())
    model = build_model(params)
    configure_model(model)
    data = mujoco.MjData(model)
    replay = Replay(log, model, data, rate)
    replay.frame()
    handle = _launch(model, data, replay.key)
    with handle:
        with handle.lock():
            handle.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTPOINT] = True
            handle.opt.flags[mujoco.mjtVisFlag.mjVIS_CONTACTFORCE] = True
            handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            handle.cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "side")
        last = time.perf_counter()
        while handle.is_running():
            now = time.perf_counter()
            replay.advance(now - last)
            last = now
            with handle.lock():
                replay.frame()
            if hasattr(handle, "set_texts"):
                handle.set_texts((None, None, replay.status(), "space pause, - slower, = faster"))
            handle.sync()
            time.sleep(1.0 / 60.0)
