"""Segmentation, extension, mode-dependent ProMPs, references, files, diagnostics."""

from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest

from impact_lfd import figstyle
from impact_lfd import learning as L
from impact_lfd.errors import (
    DataFileError,
    DomainError,
    InputError,
    LearningError,
    MissingEventError,
    ParameterError,
)
from impact_lfd.log import DONE, EVENTS, FREE, IMPACT1, IMPACT2, LIFT, RolloutLog, save_rollouts
from impact_lfd.params import Params, ProMPParams
from impact_lfd.promp import LearningWarning
from impact_lfd.state import BOX, EE

DT = 1e-3


# --------------------------------------------------------------------------
# synthetic demonstrations


def make_log(t01: float = 0.30, tg: float = 0.33, ts: float = 1.40, tp: float = 1.42, T: float = 1.6,
             dt: float = DT, k: float = 0.0) -> RolloutLog:
    """Smooth signals; modes switch at the given event times; ``k`` varies the shapes."""
    t = np.arange(int(round(T / dt)) + 1) * dt
    a = 1.0 + 0.1 * k
    # q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2] and its exact derivative
    fns = [
        (lambda s: 0.5 + 0.05 * a * np.sin(1.3 * s), lambda s: 0.065 * a * np.cos(1.3 * s)),
        (lambda s: 0.05 + 0.4 * a * (1 - np.cos(2 * s)), lambda s: 0.8 * a * np.sin(2 * s)),
        (lambda s: 0.05 * a * np.sin(4 * s + k), lambda s: 0.2 * a * np.cos(4 * s + k)),
        (lambda s: 0.25 + 0.6 * a * s - 0.2 * s**2, lambda s: 0.6 * a - 0.4 * s),
        (lambda s: 0.05 + 0.1 * np.sin(2 * s + k), lambda s: 0.2 * np.cos(2 * s + k)),
        (lambda s: 0.75 - 0.6 * a * s + 0.2 * s**2, lambda s: -0.6 * a + 0.4 * s),
        (lambda s: 0.05 + 0.1 * np.sin(2 * s - k), lambda s: 0.2 * np.cos(2 * s - k)),
    ]
    q = np.stack([f(t) for f, _ in fns], axis=1)
    qd = np.stack([g(t) for _, g in fns], axis=1)
    u = np.stack([5 * a * np.sin(5 * t), 10 + 3 * np.cos(4 * t + k), -5 * a * np.sin(5 * t),
                  10 + 3 * np.cos(4 * t - k)], axis=1)
    lam = np.zeros((t.size, 4))
    ramp = np.where(t >= tg, 20 * a * (1 - np.exp(-np.maximum(t - tg, 0) / 0.05)), 0.0)
    lam[:, 0] = ramp
    lam[:, 1] = 0.9 * ramp
    mode = np.zeros((t.size, 2), dtype=int)
    for lo, hi, m in ((-np.inf, t01, FREE), (t01, tg, IMPACT1), (tg, ts, LIFT), (ts, tp, IMPACT2),
                      (tp, np.inf, DONE)):
        mode[(t >= lo) & (t < hi)] = m
    events = {"first_ee_contact": t01, "grasp_complete": tg, "first_shelf_contact": ts, "placed": tp}
    z4 = np.zeros((t.size, 4))
    return RolloutLog(t, q, qd, u, lam, z4.copy(), z4.copy(), mode, events, "left", "left", True, None,
                      {"k": k})


def make_demos(D: int = 5, seed: int = 0, **kw) -> list[RolloutLog]:
    rng = np.random.default_rng(seed)
    logs = []
    for _ in range(D):
        t01 = 0.30 + 0.03 * rng.standard_normal()
        tg = t01 + 0.02 + 0.01 * rng.random()
        ts = 1.40 + 0.04 * rng.standard_normal()
        logs.append(make_log(t01, tg, ts, ts + 0.02, k=0.5 * rng.standard_normal(), **kw))
    return logs


#: the synthetic demonstrations follow the thesis's timing, so they use the extension
#: instants of its figs. 4-7 and 4-8 (the package default extends mode 0 to 0.8 s, mode 1 to 2.6 s)
SYNTH = Params(promp=ProMPParams(t_fw=(0.5, 2.0)))


@pytest.fixture(scope="module")
def demos() -> list[RolloutLog]:
    return make_demos()


@pytest.fixture(scope="module")
def model(demos) -> L.LearnedModel:
    return L.learn(demos, SYNTH)


# --------------------------------------------------------------------------
# segmentation and extension


def test_signals_follow_appendix_c():
    assert [s.name for s in L.MODE_SIGNALS[0]] == ["x_1", "y_1", "x_2", "y_2", "u_1x", "u_1y", "u_2x", "u_2y"]
    assert [s.name for s in L.MODE_SIGNALS[1]] == ["x_b", "y_b", "theta_b", "u_1x", "u_1y", "u_2x", "u_2y",
                                                   "lambda_N1", "lambda_N2"]
    kinds = {s.name: (s.kind, s.unit, s.hold) for s in L.MODE_SIGNALS[1]}
    assert kinds["theta_b"] == ("angle", "rad", "foh")
    assert kinds["y_b"] == ("position", "m", "foh")
    assert kinds["u_1y"] == ("input", "N", "zoh")
    assert kinds["lambda_N2"] == ("force", "N", "zoh")


def test_segment_uses_free_and_lift_samples_only():
    lg = make_log()
    s0 = L.segment(lg, 0)
    s1 = L.segment(lg, 1)
    assert np.all(s0.t < 0.30) and s0.t[0] == 0.0 and s0.t.size == int(np.sum(lg.mode_mask(FREE)))
    assert np.all((s1.t >= 0.33 - 1e-12) & (s1.t < 1.40))
    np.testing.assert_array_equal(s0.xi[:, :4], lg.q[lg.mode_mask(FREE)][:, EE])
    np.testing.assert_array_equal(s1.xi[:, :3], lg.q[lg.mode_mask(LIFT)][:, BOX])
    np.testing.assert_array_equal(s1.xi[:, 7:], lg.lambda_N[lg.mode_mask(LIFT)][:, :2])
    assert not np.any(np.isin(s0.t, lg.t[lg.mode_mask(IMPACT1)]))


def test_foh_constant_slope_equal_to_boundary_slope():
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.standard_normal((30, 3)), axis=0)
    E_bw, E_fw = 7, 11
    y = L.extend_foh(x, E_bw, E_fw)
    assert y.shape == (30 + E_bw + E_fw, 3)
    np.testing.assert_array_equal(y[E_bw:E_bw + 30], x)
    d = np.diff(y, axis=0)
    np.testing.assert_allclose(d[:E_bw], np.repeat((x[1] - x[0])[None], E_bw, 0), atol=1e-12)
    np.testing.assert_allclose(d[-E_fw:], np.repeat((x[-1] - x[-2])[None], E_fw, 0), atol=1e-12)
    # the recurrences (3-1), (3-2) literally
    for a in range(E_bw):
        np.testing.assert_allclose(y[a], y[a + 1] - (x[1] - x[0]), atol=1e-12)
    for a in range(E_bw + 30, y.shape[0]):
        np.testing.assert_allclose(y[a], y[a - 1] + (x[-1] - x[-2]), atol=1e-12)


def test_zoh_repeats_boundary_value():
    x = np.array([[1.0, -2.0], [3.0, 5.0], [4.0, 7.0]])
    y = L.extend_zoh(x, 4, 2)
    np.testing.assert_array_equal(y[:4], np.repeat(x[:1], 4, 0))
    np.testing.assert_array_equal(y[4:7], x)
    np.testing.assert_array_equal(y[7:], np.repeat(x[-1:], 2, 0))


def test_extension_counts_satisfy_3_5_and_3_6():
    rng = np.random.default_rng(42)
    for _ in range(2000):
        dt = rng.choice([1e-3, 2e-3, 5e-4, 1e-2]) * (1 + 0.01 * rng.standard_normal())
        t_bw = rng.uniform(-1, 1)
        t_fw = t_bw + rng.uniform(0.1, 3)
        n_max = int((t_fw - t_bw) / dt)
        if rng.random() < 0.2:    # exactly on the sampling grid of a domain end
            s_0 = t_bw + dt * int(rng.integers(0, n_max + 1))
            s_L = max(s_0, t_fw - dt * int(rng.integers(0, n_max + 1)))
        else:
            s_0 = rng.uniform(t_bw, t_fw)
            s_L = rng.uniform(s_0, t_fw)
        E_bw, E_fw = L.extension_counts(s_0, s_L, dt, t_bw, t_fw)
        tol = 1e-8 * dt
        s_minus = s_0 - E_bw * dt
        s_plus = s_L + E_fw * dt
        assert t_bw - tol <= s_minus <= t_bw + dt + tol
        assert t_fw - dt - tol <= s_plus <= t_fw + tol
        assert E_bw >= 0 and E_fw >= 0


def test_extended_data_keeps_step_and_reaches_common_instants(demos):
    pp = ProMPParams()
    ext = L.extended_data(demos, pp)
    for i in (0, 1):
        for e, lg in zip(ext[i], demos, strict=True):
            np.testing.assert_allclose(np.diff(e.t), DT, rtol=1e-6)
            assert pp.t_bw[i] - 1e-9 <= e.t[0] <= pp.t_bw[i] + DT + 1e-9
            assert pp.t_fw[i] - DT - 1e-9 <= e.t[-1] <= pp.t_fw[i] + 1e-9
            assert e.original.sum() == np.sum(lg.mode_mask(L.MODE_OF[i]))
            assert e.E_bw == int(np.argmax(e.original)) and e.E_fw == e.t.size - e.E_bw - e.original.sum()
            np.testing.assert_array_equal(e.t[e.original], lg.t[lg.mode_mask(L.MODE_OF[i])])
    # the numbers of extended points differ between demonstrations (3-7)
    assert len({e.E_fw for e in ext[0]}) > 1


# --------------------------------------------------------------------------
# learning and references


def test_learn_fits_and_references(demos, model):
    ref = model.reference()
    assert model.promps[0].Z == 50 and model.promps[1].Z == 200
    pp = SYNTH.promp
    assert model.domain(0) == (pp.t_bw[0], pp.t_fw[0]) and model.domain(1) == (pp.t_bw[1], pp.t_fw[1])
    lg = demos[0]
    m0, m1 = lg.mode_mask(FREE), lg.mode_mask(LIFT)
    # the mean follows the demonstrations closely (5 similar demos)
    for n in np.flatnonzero(m0)[::37]:
        t = float(lg.t[n])
        assert ref.q_ref(t, 0).shape == (4,)
        np.testing.assert_allclose(ref.q_ref(t, 0), lg.q[n, EE], atol=0.02)
        np.testing.assert_allclose(ref.qd_ref(t, 0), lg.qd[n, EE], atol=0.15)
        assert ref.u_ff(t, 0).shape == (4,)
    for n in np.flatnonzero(m1)[::53]:
        t = float(lg.t[n])
        np.testing.assert_allclose(ref.q_ref(t, 1), lg.q[n, BOX], atol=0.05)
        assert ref.lambda_ref(t, 1).shape == (2,)
    # arrays of times and scalar times agree
    tt = np.linspace(0.0, 1.9, 17)
    np.testing.assert_allclose(ref.q_ref(tt, 1), np.stack([ref.q_ref(float(t), 1) for t in tt]), atol=1e-12)
    np.testing.assert_allclose(ref.qd_ref(tt, 1), np.stack([ref.qd_ref(float(t), 1) for t in tt]), atol=1e-9)
    # the returned arrays are copies
    a = ref.q_ref(0.4, 1)
    a[:] = 1e9
    assert ref.q_ref(0.4, 1)[0] < 1e3
    # each demonstration's own fit reproduces its data
    diag = L.diagnostics(model, demos)
    for i in ("0", "1"):
        for name, s in diag["modes"][i]["signals"].items():
            # mode 0 spreads Z = 50 RBFs over [-0.2, 0.8] s (centre spacing 2 sigma): < 0.3 % of the
            # range, well inside the issue's 2 % target for inputs
            assert s["rms_residual"] < 3e-3 * max(s["range"], 1.0), (i, name, s)


def test_reference_domain_errors(model):
    ref = model.reference()
    ref.q_ref(-0.2, 0)
    ref.q_ref(0.5, 0)
    for t, i in ((-0.2001, 0), (0.5001, 0), (-1e-6, 1), (2.0001, 1), (math.nan, 1)):
        with pytest.raises(DomainError, match="outside"):
            ref.q_ref(t, i)
        with pytest.raises(DomainError):
            ref.qd_ref(t, i)
    with pytest.raises(DomainError):
        ref.u_ff(np.array([0.1, 2.5]), 1)
    with pytest.raises(DomainError):
        ref.lambda_ref(3.0, 1)
    # a failed evaluation does not poison the cache
    good = ref.q_ref(1.0, 1)
    with pytest.raises(DomainError):
        ref.q_ref(5.0, 1)
    np.testing.assert_array_equal(ref.q_ref(1.0, 1), good)
    with pytest.raises(LearningError):
        ref.q_ref(0.1, 2)
    with pytest.raises(LearningError):
        ref.q_ref(0.1, -1)
    with pytest.raises(LearningError, match="normal-force"):
        ref.lambda_ref(0.1, 0)


def test_scalar_reference_is_fast(model):
    ref = model.reference()
    ts = np.linspace(0.1, 1.9, 2000)
    ref.q_ref(0.05, 1)
    t0 = time.perf_counter()
    for t in ts:
        t = float(t)
        ref.q_ref(t, 1)
        ref.qd_ref(t, 1)
        ref.u_ff(t, 1)
        ref.lambda_ref(t, 1)
    per_step = (time.perf_counter() - t0) / ts.size
    # generous bound for slow CI machines; typically ~10 us
    assert per_step < 200e-6, per_step


def test_sample_reference_uses_the_given_generator(model):
    r1 = model.sample_reference(np.random.default_rng(3))
    r2 = model.sample_reference(np.random.default_rng(3))
    r3 = model.sample_reference(np.random.default_rng(4))
    np.testing.assert_array_equal(r1.q_ref(1.0, 1), r2.q_ref(1.0, 1))
    assert not np.array_equal(r1.q_ref(1.0, 1), r3.q_ref(1.0, 1))
    mean = model.reference().q_ref(1.0, 1)
    std = model.promps[1].std(1.0)[:3]
    assert np.all(np.abs(r1.q_ref(1.0, 1) - mean) <= 6 * std + 1e-12)


def test_save_load_round_trip(tmp_path, demos, model):
    path = model.save(tmp_path / "model.npz")
    back = L.load_model(path)
    for p, q in zip(model.promps, back.promps, strict=True):
        for k in ("mean_w", "cov_w", "centres", "weights"):
            assert np.array_equal(getattr(p, k), getattr(q, k)), k
        assert (p.h, p.t_bw, p.t_fw, p.names) == (q.h, q.t_bw, q.t_fw, q.names)
    for k in ("events", "counts", "bounds", "dts"):
        assert np.array_equal(getattr(model, k), getattr(back, k))
    assert back.promp_params == model.promp_params
    assert back.params == model.params and Params.from_dict(back.params) == SYNTH
    assert back.provenance == model.provenance
    r, rb = model.reference(), back.reference()
    for t in (0.0, 0.77, 2.0):
        assert np.array_equal(r.q_ref(t, 1), rb.q_ref(t, 1))
        assert np.array_equal(r.lambda_ref(t, 1), rb.lambda_ref(t, 1))
    assert L.diagnostics(back, demos) == L.diagnostics(model, demos)
    # wrong kind / corrupted file
    from impact_lfd.io import save_npz

    other = save_npz(tmp_path / "other.npz", {"a": np.zeros(2)}, kind="run", schema_version=1)
    with pytest.raises(DataFileError, match="other.npz"):
        L.load_model(other)
    bad = save_npz(tmp_path / "bad.npz", {"a": np.zeros(2)}, kind=L.MODEL_KIND, schema_version=1)
    with pytest.raises(DataFileError, match="bad.npz"):
        L.load_model(bad)


def test_diagnostics_shape_and_boundary_issue(demos, model):
    diag = L.diagnostics(model, demos)
    assert set(diag) == {"modes", "boundary_issue_ratio", "ripple"}
    assert set(diag["modes"]) == {"0", "1"} == set(diag["ripple"])
    assert set(diag["ripple"]["0"]["signals"]) == {"x_1", "y_1", "x_2", "y_2"}
    assert list(diag["modes"]["1"]["signals"]) == [s.name for s in L.MODE_SIGNALS[1]]
    for m in diag["modes"].values():
        assert set(m) == {"signals"}
        for s in m["signals"].values():
            assert set(s) == {"rms_residual", "range", "unit", "velocity_error_rel"}
    s = diag["modes"]["0"]["signals"]["x_1"]
    assert s["unit"] == "m" and s["range"] > 0.1
    assert diag["modes"]["1"]["signals"]["theta_b"]["unit"] == "rad"
    assert diag["modes"]["1"]["signals"]["lambda_N1"]["unit"] == "N"
    # the analytic derivative (2-15, 2-16) matches the numerical derivative of the mean
    for m in diag["modes"].values():
        for name, s in m["signals"].items():
            assert s["velocity_error_rel"] < 1e-3, (name, s)
    # the extension removes the boundary issue (section 3-2-1)
    bi = L.boundary_issue(model, demos)
    assert bi["err_with"] < 0.05 * 0.6
    assert diag["boundary_issue_ratio"] == pytest.approx(bi["ratio"])
    assert diag["boundary_issue_ratio"] > 3
    json.dumps(diag, allow_nan=False)


def test_classical_baseline(demos):
    cl = L.fit_classical(demos, Params())
    t_end = min(lg.t[-1] for lg in demos)
    assert cl.domain == (0.0, t_end)
    pp = Params().promp
    assert cl.promp.Z == round(199 * t_end / (pp.t_fw[1] - pp.t_bw[1])) + 1
    assert cl.q_ref(0.5).shape == (7,) and cl.qd_ref(0.5).shape == (7,)
    assert cl.u_ff(0.5).shape == (4,) and cl.lambda_ref(0.5).shape == (2,)
    np.testing.assert_allclose(cl.q_ref(0.8)[:3], np.mean([lg.q[800, :3] for lg in demos], axis=0), atol=0.02)
    with pytest.raises(DomainError):
        cl.q_ref(t_end + 0.01)
    with pytest.raises(DomainError):
        cl.u_ff(-0.001)
    short = make_demos(3, seed=5)
    short[1] = make_log(T=1.45)
    cl2 = L.fit_classical(short, Params(), Z=40)
    assert cl2.promp.Z == 40 and cl2.domain[1] == pytest.approx(1.45)
    s = cl2.sample_reference(np.random.default_rng(0))
    assert s.q_ref(1.0).shape == (7,)


def test_learn_command(tmp_path, demos, capsys):
    p = Params()
    dpath = save_rollouts(tmp_path / "demos.npz", demos, header={"params": p.to_dict(), "seed": 7})
    out = tmp_path / "model.npz"
    diag = L.learn_command(dpath, out)
    printed = capsys.readouterr().out
    assert "x_1" in printed and "lambda_N2" in printed and "RMS" in printed
    assert out.exists() and (tmp_path / "model.json").exists()
    assert json.loads((tmp_path / "model.json").read_text()) == json.loads(json.dumps(diag))
    m = L.load_model(out)
    assert m.provenance["demos"] == str(dpath) and m.provenance["demos_header"]["seed"] == 7
    # params from the header are used
    p2 = p.replace(promp=ProMPParams(Z=(30, 100)))
    dpath2 = save_rollouts(tmp_path / "demos2.npz", demos, header={"params": p2.to_dict()})
    L.learn_command(dpath2, tmp_path / "model2.npz")
    assert L.load_model(tmp_path / "model2.npz").promps[1].Z == 100
    # no params in the header: defaults
    dpath3 = save_rollouts(tmp_path / "demos3.npz", demos)
    L.learn_command(dpath3, tmp_path / "model3.npz")
    assert L.load_model(tmp_path / "model3.npz").promps[1].Z == 200
    with pytest.raises(DataFileError, match="nothere"):
        L.learn_command(tmp_path / "nothere.npz", tmp_path / "m.npz")
    with pytest.raises(InputError):
        L.learn_command(dpath, tmp_path / "model.txt")


# --------------------------------------------------------------------------
# bad input


def _broken(**changes) -> list[RolloutLog]:
    logs = make_demos(3, seed=1)
    logs[1] = dataclasses.replace(logs[1], **changes)
    return logs


def test_bad_input_empty():
    with pytest.raises(LearningError, match="no demonstrations"):
        L.learn([], Params())
    with pytest.raises(LearningError, match="demos.npz.*no demonstrations"):
        L.learn([], Params(), source="demos.npz")
    with pytest.raises(LearningError, match="no demonstrations"):
        L.fit_classical([], Params())


@pytest.mark.parametrize("event", ["first_ee_contact", "grasp_complete", "first_shelf_contact"])
def test_bad_input_missing_event(event):
    lg = make_log()
    ev = dict(lg.events)
    ev[event] = math.nan
    logs = _broken(events=ev)
    with pytest.raises(MissingEventError, match=f"my_demos.npz: demonstration 1: event '{event}'"):
        L.learn(logs, Params(), source="my_demos.npz")


def test_bad_input_missing_mode():
    lg = make_log()
    mode = lg.mode.copy()
    mode[lg.mode_mask(LIFT)] = IMPACT2
    with pytest.raises(MissingEventError, match=r"demonstration 1: no samples in mode \(1, 0\)"):
        L.learn(_broken(mode=mode), Params(), source="x.npz")
    mode = lg.mode.copy()
    mode[lg.mode_mask(FREE)] = IMPACT1
    with pytest.raises(MissingEventError, match=r"no samples in mode \(0, 0\)"):
        L.learn(_broken(mode=mode), Params())
    mode = lg.mode.copy()
    mode[np.flatnonzero(lg.mode_mask(LIFT))[100]] = IMPACT2
    with pytest.raises(LearningError, match="contiguous"):
        L.learn(_broken(mode=mode), Params())


@pytest.mark.parametrize("array", ["q", "qd", "u", "lambda_N", "t"])
def test_bad_input_nan(array):
    lg = make_log()
    a = getattr(lg, array).astype(float).copy()
    if a.ndim == 1:
        a[500] = math.nan
    else:
        a[500, 0] = math.nan
    with pytest.raises(LearningError, match=f"f.npz: demonstration 1: {array} contains NaN"):
        L.learn(_broken(**{array: a}), Params(), source="f.npz")


def test_bad_input_shapes_and_time():
    lg = make_log()
    with pytest.raises(LearningError, match="shape"):
        L.learn(_broken(q=lg.q[:, :5]), Params())
    t = lg.t.copy()
    t[700:] += 0.01
    with pytest.raises(LearningError, match="uniform"):
        L.learn(_broken(t=t), Params())


def test_bad_input_data_outside_domain():
    logs = make_demos(2)
    with pytest.raises(LearningError, match="not inside the extension domain"):
        L.learn(logs, ProMPParams(t_fw=(0.2, 2.0)))
    with pytest.raises(LearningError, match="not inside"):
        L.learn(logs, ProMPParams(t_bw=(-0.2, 0.5)))


def test_bad_hyper_parameters():
    # ProMPParams refuses them at construction ...
    with pytest.raises(ParameterError):
        ProMPParams(Z=(0, 200))
    with pytest.raises(ParameterError):
        ProMPParams(h=0.0)
    with pytest.raises(ParameterError):
        ProMPParams(t_bw=(0.9, 0.0))
    # ... and learn() checks again objects that bypassed that validation
    logs = make_demos(2)
    for name, value, msg in (("Z", (0, 200), "Z"), ("Z", (50, 2.5), "Z"), ("h", 0.0, "h"), ("h", -1e-4, "h"),
                             ("t_bw", (0.6, 0.0), "t_bw"), ("t_fw", (0.5, -1.0), "t_bw"),
                             ("lambda_reg", -1.0, "lambda_reg"), ("h", math.nan, "h")):
        pp = ProMPParams()
        object.__setattr__(pp, name, value)
        with pytest.raises(LearningError, match=msg):
            L.learn(logs, pp)
    with pytest.raises(LearningError):
        L.learn(logs, {"Z": 3})


def test_single_demonstration_warns_and_has_zero_covariance():
    with pytest.warns(LearningWarning, match="D = 1"):
        m = L.learn(make_demos(1), Params())
    for p in m.promps:
        assert np.all(p.cov_w == 0)
        assert np.all(p.std(np.linspace(p.t_bw, p.t_fw, 11)) == 0)
    r = m.sample_reference(np.random.default_rng(0))
    np.testing.assert_allclose(r.q_ref(1.0, 1), m.reference().q_ref(1.0, 1), atol=1e-14)


def test_diagnostics_refuses_other_demonstrations(model):
    with pytest.raises(LearningError, match="same set"):
        L.diagnostics(model, make_demos(2))


def test_event_order_checked():
    lg = make_log()
    ev = dict(lg.events)
    ev["grasp_complete"] = 0.1
    with pytest.raises(LearningError, match="out of order"):
        L.learn(_broken(events=ev), Params())


@pytest.mark.slow
def test_plots_render(tmp_path, monkeypatch):
    from impact_lfd import plots_learning as PL

    monkeypatch.setattr(figstyle, "DPI", 40)      # the content, not the resolution, is under test
    logs = make_demos(2, seed=3)
    paths = PL.plot_all(L.learn(logs, Params()), logs, tmp_path / "figs")
    assert [p.name for p in paths] == [
        "fig3-2_foh_extension.png", "fig3-3_zoh_extension.png", "fig3-6_boundary_issue.png",
        "fig3-7_common_instants.png",
        "fig4-7_x1_mode0.png", "fig4-8_u1y_mode1.png", "fig4-9_theta_b.png", "fig4-10_theta_b_velocity.png",
        "figD-1_inputs_mode0.png", "figD-2_positions_mode0.png", "figD-3_inputs_mode1.png",
        "figD-4_box_forces_mode1.png"]
    for p in paths:
        assert p.exists() and p.stat().st_size > 5_000
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_all_events_listed():
    assert set(L.REQUIRED_EVENTS) <= set(EVENTS)


def test_velocity_ripple_grows_with_the_basis_spacing(seed0_demos):
    """MODEL.json's ripple: the mean velocity's oscillation at the RBF spacing (issue: extension instants)."""
    from impact_lfd.learning import learn as _learn
    from impact_lfd.learning.diagnostics import velocity_ripple

    p = Params()
    thesis = velocity_ripple(_learn(seed0_demos, p))
    wider = velocity_ripple(_learn(seed0_demos, p.replace(promp=p.promp.replace(t_fw=(0.6, 2.2)))))
    assert wider["0"]["spacing_ms"] > thesis["0"]["spacing_ms"]
    for s in ("x_1", "x_2"):
        assert wider["0"]["signals"][s]["max_abs"] > 2 * thesis["0"]["signals"][s]["max_abs"] > 0
        assert 0 < thesis["0"]["signals"][s]["percent_of_range"] < 5
