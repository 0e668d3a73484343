"""impact-lfd view: the headless replay loop, the key handling and the no-display message."""

import mujoco
import numpy as np
import pytest

from impact_lfd.cli import main
from impact_lfd.errors import InputError
from impact_lfd.log import LIFT, save_rollouts
from impact_lfd.model import build_model, qpos_adr
from impact_lfd.params import Params
from impact_lfd.viewer import (
    KEY_BACKSPACE,
    KEY_EQUAL,
    KEY_MINUS,
    KEY_RIGHT,
    KEY_SPACE,
    Replay,
    display_available,
    load_run,
    replay_frame,
    view,
)


@pytest.fixture(scope="module")
def run_file(seed0_demos, tmp_path_factory):
    path = tmp_path_factory.mktemp("view") / "run.npz"
    save_rollouts(path, [seed0_demos[0]], kind="execution", header={"params": Params().to_dict()})
    return path


def test_replay_frame_sets_the_logged_state_and_contacts(seed0_demos):
    from impact_lfd.render import _LogPlayer

    log = seed0_demos[0]
    model = build_model(Params())
    data = mujoco.MjData(model)
    player = _LogPlayer(log, model)
    k = int(np.flatnonzero(log.mode_mask(LIFT))[len(np.flatnonzero(log.mode_mask(LIFT))) // 2])
    mode = replay_frame(model, data, player, float(log.t[k]))
    assert mode == LIFT
    np.testing.assert_array_equal(data.qpos[qpos_adr(model)], log.q[k])
    # mj_forward ran: the grasp's contacts exist and carry force (what the viewer draws)
    assert data.ncon >= 2
    f = np.zeros(6)
    mujoco.mj_contactForce(model, data, 0, f)
    assert abs(f[0]) > 0.1


def test_replay_clock_and_keys(seed0_demos):
    log = seed0_demos[0]
    model = build_model(Params())
    r = Replay(log, model, mujoco.MjData(model))
    t0, t1 = r.t0, r.t1
    assert r.advance(0.1) == pytest.approx(t0 + 0.1)
    r.key(KEY_MINUS)
    r.key(KEY_MINUS)
    assert r.rate == 0.25
    assert r.advance(0.4) == pytest.approx(t0 + 0.2)          # slow motion
    r.key(KEY_EQUAL)
    assert r.rate == 0.5
    r.key(KEY_SPACE)
    assert r.paused and r.advance(1.0) == pytest.approx(t0 + 0.2)  # paused
    i = int(np.searchsorted(log.t, r.t, side="right")) - 1
    r.key(KEY_RIGHT)
    assert r.t == log.t[i + 1]
    r.key(KEY_SPACE)
    r.key(KEY_BACKSPACE)
    assert r.t == t0
    r.advance((t1 - t0) / r.rate + 0.01)                     # loops at the end
    assert t0 <= r.t < t0 + 0.02
    r.frame()
    assert "t = " in r.status()


def test_load_run_reads_runs_and_demos(run_file, tmp_path, seed0_demos):
    log, params = load_run(run_file)
    assert len(log) == len(seed0_demos[0]) and isinstance(params, Params)
    with pytest.raises(InputError, match="--index"):
        load_run(run_file, index=3)


def test_no_display_one_line(run_file, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert not display_available()
    with pytest.raises(InputError, match="no display"):
        view(run_file)
    assert main(["view", str(run_file)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "videos" in err and "impact-lfd reproduce" in err


def test_unusable_display_is_reported_not_hung(run_file, monkeypatch, capsys):
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("DISPLAY", ":9137")  # no X server there
    assert main(["view", str(run_file)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot open the MuJoCo viewer" in err
