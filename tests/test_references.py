"""Quintic references (eq. 4-29) and the noisy demonstration references (App. C)."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from impact_lfd.errors import MissingEventError, ParameterError
from impact_lfd.params import DemoParams, Params
from impact_lfd.references import (
    DemoReference,
    QuinticSpline,
    quintic_coefficients,
    sample_demo_reference,
)
from impact_lfd.state import BOX, EE

PARAMS = Params()


def _poly(c: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """p, v, a of the quintic with coefficients c (6, n) at local time s."""
    k = np.arange(6)
    p = (s ** k) @ c
    v = (k[1:] * s ** (k[1:] - 1)) @ c[1:]
    a = (k[2:] * (k[2:] - 1) * s ** (k[2:] - 2)) @ c[2:]
    return p, v, a


# --------------------------------------------------------------------------
# eq. (4-29)


def test_quintic_boundary_conditions_random_segments():
    rng = np.random.default_rng(0)
    for _ in range(200):
        T = rng.uniform(0.1, 2.0)
        b = rng.uniform(-2.0, 2.0, size=(6, 3))
        c = quintic_coefficients(T, *b)
        assert c.shape == (6, 3)
        for s, (p, v, a) in ((0.0, b[:3]), (T, b[3:])):
            got = _poly(c, s)
            for name, g, want in zip(("p", "v", "a"), got, (p, v, a), strict=True):
                np.testing.assert_allclose(g, want, rtol=0, atol=1e-9, err_msg=f"{name} at s={s}, {T=}")


def test_quintic_scalar_and_spline_ends():
    rng = np.random.default_rng(1)
    for _ in range(50):
        t0, T = rng.uniform(-1, 1), rng.uniform(0.1, 2.0)
        b = rng.uniform(-2.0, 2.0, size=(6, 2))
        S = QuinticSpline([t0, t0 + T], b[[0, 3]], b[[1, 4]], b[[2, 5]])
        for tt, want in ((t0, b[:3]), (t0 + T, b[3:])):
            for g, w in zip(S(tt), want, strict=True):
                np.testing.assert_allclose(g, w, rtol=0, atol=1e-9)
    c = quintic_coefficients(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    np.testing.assert_allclose(c, [0, 0, 0, 10, -15, 6], atol=1e-12)   # min-jerk rest to rest


def test_quintic_rejects_bad_duration():
    with pytest.raises(ParameterError, match="duration"):
        quintic_coefficients(0.0, 0, 0, 0, 1, 0, 0)


def _random_spline(rng, K=6, n=3):
    t = np.cumsum(rng.uniform(0.1, 0.6, K)) - 0.3
    return QuinticSpline(t, rng.normal(size=(K, n)), rng.normal(size=(K, n)), rng.normal(size=(K, n)))


def test_spline_c2_and_via_points():
    rng = np.random.default_rng(2)
    S = _random_spline(rng)
    for j in range(S.n_segments):
        T = S.t[j + 1] - S.t[j]
        left = _poly(S.coef[j], 0.0)
        right = _poly(S.coef[j], T)
        for g, w in zip(left, (S.p[j], S.v[j], S.a[j]), strict=True):
            np.testing.assert_allclose(g, w, atol=1e-9)
        for g, w in zip(right, (S.p[j + 1], S.v[j + 1], S.a[j + 1]), strict=True):
            np.testing.assert_allclose(g, w, atol=1e-9)
    # continuity through the evaluator just before and after each inner via point (the jerk
    # jumps there, by up to ~3e4 m/s^3 for these random via points: a differs by ~jerk * eps)
    eps = 1e-10
    for tk in S.t[1:-1]:
        lo, hi = S(tk - eps), S(tk + eps)
        for x, y, tol in zip(lo, hi, (1e-8, 1e-8, 1e-5), strict=True):
            np.testing.assert_allclose(x, y, rtol=0, atol=tol)


def test_spline_extrapolation_is_first_order_hold():
    rng = np.random.default_rng(3)
    S = _random_spline(rng)
    for dt in (1e-6, 0.1, 1.0):
        p, v, a = S(S.t_end + dt)
        np.testing.assert_allclose(p, S.p[-1] + S.v[-1] * dt, atol=1e-12)
        np.testing.assert_allclose(v, S.v[-1], atol=0)
        np.testing.assert_array_equal(a, 0.0)
        p, v, a = S(S.t_start - dt)
        np.testing.assert_allclose(p, S.p[0] - S.v[0] * dt, atol=1e-12)
        np.testing.assert_allclose(v, S.v[0], atol=0)
        np.testing.assert_array_equal(a, 0.0)


def test_spline_sample_matches_scalar_calls():
    rng = np.random.default_rng(4)
    S = _random_spline(rng)
    ts = np.linspace(S.t_start - 0.5, S.t_end + 0.5, 301)
    P, V, A = S.sample(ts)
    for n, t in enumerate(ts):
        p, v, a = S(t)
        np.testing.assert_allclose(P[n], p, atol=1e-10)
        np.testing.assert_allclose(V[n], v, atol=1e-10)
        np.testing.assert_allclose(A[n], a, atol=1e-9)


def test_spline_returns_copies():
    S = QuinticSpline([0.0, 1.0], [[0.0], [1.0]], [[0.0], [0.5]], [[0.0], [0.0]])
    p, v, a = S(2.0)
    v[0] = 99.0
    a[0] = 99.0
    np.testing.assert_array_equal(S(2.0)[1], [0.5])
    np.testing.assert_array_equal(S(2.0)[2], [0.0])


@pytest.mark.parametrize("bad, match", [
    (dict(t=[0.0, 0.0]), "strictly increasing"),
    (dict(t=[0.0]), ">= 2 via points"),
    (dict(p=[[0.0], [np.nan]]), "NaN"),
])
def test_spline_rejects_bad_via_points(bad, match):
    kw = dict(t=[0.0, 1.0], p=[[0.0], [1.0]], v=[[0.0], [0.0]], a=[[0.0], [0.0]])
    kw.update(bad)
    if len(kw["t"]) == 1:
        kw.update(p=[[0.0]], v=[[0.0]], a=[[0.0]])
    with pytest.raises(ParameterError, match=match):
        QuinticSpline(**kw)


def test_spline_evaluation_is_fast():
    """The controller calls it every 1 ms; goal < 10 us, asserted loosely (CI noise)."""
    ref = sample_demo_reference(PARAMS, np.random.default_rng(0))
    ts = np.linspace(0.0, 0.5, 2000).tolist()
    for t in ts[:100]:
        ref.ee_ref(t)
    t0 = time.perf_counter()
    for t in ts:
        ref.ee_ref(t)
    per_call = (time.perf_counter() - t0) / len(ts)
    assert per_call < 50e-6, f"ee_ref takes {per_call * 1e6:.1f} us per call"


# --------------------------------------------------------------------------
# demonstration references


def _grasp(ref: DemoReference, t_start: float = 0.4):
    return ref.lift_reference(t_start, [ref.q0[0], 0.05, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])


def test_same_seed_same_reference_bit_for_bit():
    a = sample_demo_reference(PARAMS, np.random.default_rng(123))
    b = sample_demo_reference(PARAMS, np.random.default_rng(123))
    _grasp(a)
    _grasp(b)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    for t in (0.0, 0.2, 0.37, 0.6, 1.0, 1.7, 2.2):
        for x, y in zip(a.ee_ref(t) + a.box_ref(t), b.ee_ref(t) + b.box_ref(t), strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.force_ref(t), b.force_ref(t))


def test_different_seeds_differ():
    a = sample_demo_reference(PARAMS, np.random.default_rng(1))
    b = sample_demo_reference(PARAMS, np.random.default_rng(2))
    assert not np.array_equal(a.q0, b.q0)
    assert not np.array_equal(a.ee.v[-1], b.ee.v[-1])
    assert not np.array_equal(a.lift_p, b.lift_p)


def test_uses_only_the_passed_generator():
    np.random.seed(0)
    a = sample_demo_reference(PARAMS, np.random.default_rng(5)).to_dict()
    np.random.seed(1)
    b = sample_demo_reference(PARAMS, np.random.default_rng(5)).to_dict()
    assert a == b


def test_bernoulli_sign_negative_about_80_percent():
    n, p = 2000, PARAMS.demo.p_theta_negative
    rng = np.random.default_rng(7)
    neg = 0
    for _ in range(n):
        ref = sample_demo_reference(PARAMS, rng)
        th = ref.lift_p[:, 2]
        signed = np.asarray(PARAMS.demo.lift_theta_signed)
        assert np.all(np.sign(th[signed]) == ref.theta_sign)   # the sign is shared by vp 4 and 5
        np.testing.assert_array_equal(th[~signed], 0.0)
        neg += ref.theta_sign < 0
    tol = 5 * math.sqrt(n * p * (1 - p))                        # 5 binomial standard deviations
    assert abs(neg - n * p) < tol, f"{neg} of {n} negative, expected {n * p:.0f} +- {tol:.0f}"


def test_bernoulli_probability_is_honoured():
    for p in (0.0, 1.0):
        P = Params(demo=DemoParams(p_theta_negative=p))
        signs = {sample_demo_reference(P, np.random.default_rng(s)).theta_sign for s in range(50)}
        assert signs == ({1.0} if p == 0.0 else {-1.0})


def test_initial_state_and_mode0_reference():
    mp, dp = PARAMS.model, PARAMS.demo
    for seed in range(20):
        ref = sample_demo_reference(PARAMS, np.random.default_rng(seed))
        q0 = ref.q0
        assert q0.shape == (7,) and ref.qd0.shape == (7,) and not ref.qd0.any()
        assert q0[1] == pytest.approx(mp.h_b / 2) and q0[2] == 0.0           # on the floor, flat
        assert abs(q0[0] - dp.box_x0) < 6 * dp.box_x0_std
        x1, y1, x2, y2 = q0[EE]
        assert x1 < q0[0] - mp.w_b / 2 and x2 > q0[0] + mp.w_b / 2            # EE 1 left, EE 2 right
        assert x2 < mp.x_shelf                                                  # not under the shelf
        p, v, a = ref.ee_ref(0.0)
        np.testing.assert_allclose(p, q0[EE], atol=1e-12)
        np.testing.assert_array_equal(v, 0.0)
        # final via point: inside the nominal box, moving inwards
        pf, vf, af = ref.ee_ref(dp.ee_t_end)
        assert dp.box_x0 - mp.w_b / 2 < pf[0] < dp.box_x0 < pf[2] < dp.box_x0 + mp.w_b / 2
        assert vf[0] > 0.15 and vf[2] < -0.15
        np.testing.assert_allclose(af, 0.0, atol=1e-9)
        # the reference reaches the (noisy) box sides at non-zero speed, at ~0.3-0.4 s
        ts = np.arange(0.0, 1.0, 1e-3)
        P, V, _ = ref.ee.sample(ts)
        i1 = np.argmax(P[:, 0] >= q0[0] - mp.w_b / 2)
        i2 = np.argmax(P[:, 2] <= q0[0] + mp.w_b / 2)
        for i, vi in ((i1, V[i1, 0]), (i2, -V[i2, 2])):
            assert 0.28 < ts[i] < 0.45 and vi > 0.15
        # late contact: the reference keeps going inwards past its end
        assert ref.ee_ref(0.6)[0][0] > pf[0] and ref.ee_ref(0.6)[0][2] < pf[2]


def test_lift_reference_starts_at_measured_state():
    ref = sample_demo_reference(PARAMS, np.random.default_rng(3))
    with pytest.raises(MissingEventError, match="lift_reference"):
        ref.box_ref(1.0)
    qb, qbd, qbdd = np.array([0.41, 0.052, 0.01]), np.array([0.02, 0.01, -0.1]), np.array([0.5, 1.0, 0.0])
    L = ref.lift_reference(0.42, qb, qbd, qbdd, lambda0=5.0)
    p, v, a = ref.box_ref(0.42)
    np.testing.assert_allclose(p, qb, atol=1e-12)
    np.testing.assert_allclose(v, qbd, atol=1e-12)
    np.testing.assert_allclose(a, qbdd, atol=1e-12)
    assert L.box.n_segments == 4 and L.box.ndim == 3                       # four sequential quintics
    assert L.t_end == pytest.approx(0.42 + PARAMS.demo.lift_tau[-1])
    np.testing.assert_allclose(ref.force_ref(0.42), [5.0, 5.0])
    np.testing.assert_allclose(ref.force_ref(0.42 + PARAMS.demo.force_ramp_time), PARAMS.demo.force_ref)
    np.testing.assert_allclose(ref.force_ref(3.0), PARAMS.demo.force_ref)
    np.testing.assert_allclose(ref.force_ref(0.3), [5.0, 5.0])            # held before the start
    f = np.array([ref.force_ref(t)[0] for t in np.linspace(0.42, 0.6, 50)])
    assert np.all(np.diff(f) >= -1e-12)                                     # a monotone ramp


def _lift_samples(ref: DemoReference, t_start: float):
    L = _grasp(ref, t_start)
    t = np.arange(t_start, t_start + 1.6, 1e-3)
    return t, *L.box.sample(t)


def test_lift_reference_is_physically_sensible():
    """Shelf-edge clearance, final placement, timing and accelerations (Appendix C)."""
    mp, cp, dp = PARAMS.model, PARAMS.controller, PARAMS.demo
    w, h = mp.w_b, mp.h_b
    for seed in range(40):
        ref = sample_demo_reference(PARAMS, np.random.default_rng(seed))
        for t_start in (0.36, 0.45):
            t, P, V, A = _lift_samples(ref, t_start)
            xb, yb, th = P.T
            c, s = np.cos(th), np.sin(th)
            p3 = np.stack([xb - w / 2 * c + h / 2 * s, yb - w / 2 * s - h / 2 * c], axis=1)
            p4 = np.stack([xb + w / 2 * c + h / 2 * s, yb + w / 2 * s - h / 2 * c], axis=1)
            straddle = (p4[:, 0] >= mp.x_shelf) & (p3[:, 0] < mp.x_shelf + 0.02)
            assert straddle.any()
            bottom = np.minimum(p3[:, 1], p4[:, 1])[straddle]
            assert bottom.min() > mp.y_shelf + 0.015, f"{seed=}: clearance {bottom.min() - mp.y_shelf:.4f} m"
            # ends wholly on the shelf, slightly below its top, going down
            pe, ve, _ = ref.box_ref(ref.lift.t_end)
            assert pe[0] - w / 2 > mp.x_shelf + 0.05
            assert mp.y_shelf + h / 2 - 0.02 < pe[1] < mp.y_shelf + h / 2  # 15 mm below (DemoParams)
            assert ve[1] < 0
            assert 0.005 < abs(pe[2]) < 0.04
            # both corners reach the shelf top, near-simultaneously, before ~2 s
            on3 = (p3[:, 0] >= mp.x_shelf) & (p3[:, 1] <= mp.y_shelf)
            on4 = (p4[:, 0] >= mp.x_shelf) & (p4[:, 1] <= mp.y_shelf)
            t3, t4 = t[np.argmax(on3)], t[np.argmax(on4)]
            assert on3.any() and on4.any() and max(t3, t4) < 2.0 and abs(t3 - t4) < 0.05
            assert (t4 < t3) == (pe[2] < 0)                                 # theta < 0: right corner first
            # moderate accelerations: holding needs lambda_N >= m (g + a) / (2 mu) < lambda_N^min
            a_max = np.abs(A).max(axis=0)
            assert a_max[0] < 6.0 and a_max[1] < 6.0, f"{seed=}: peak accelerations {a_max}"
            need = mp.m_b * (mp.g + a_max[1]) / (2 * mp.mu_w)
            assert need < cp.lambda_N_min < dp.force_ref


def test_demo_reference_dict_round_trip():
    ref = sample_demo_reference(PARAMS, np.random.default_rng(11))
    d0 = json.loads(json.dumps(ref.to_dict()))
    assert d0["lift"] is None
    _grasp(ref, 0.41)
    d = json.loads(json.dumps(ref.to_dict()))
    back = DemoReference.from_dict(d)
    for t in (0.1, 0.5, 1.2, 1.9):
        for x, y in zip(ref.ee_ref(t) + ref.box_ref(t), back.ee_ref(t) + back.box_ref(t), strict=True):
            np.testing.assert_array_equal(x, y)
    assert set(d["noise"]) >= {"box_x0", "ee_q0", "ee_vf", "lift_x", "lift_y", "lift_theta", "theta_sign"}
    np.testing.assert_array_equal(back.q0[BOX], ref.q0[BOX])


# --------------------------------------------------------------------------
# DemoParams


def test_demo_params_json_round_trip():
    p = Params()
    assert Params.from_dict(json.loads(json.dumps(p.to_dict()))) == p


@pytest.mark.parametrize("changes, match", [
    (dict(lift_tau=(0.0, 0.5, 0.4, 1.0, 1.4)), "strictly increasing"),
    (dict(lift_tau=(0.1, 0.5, 0.8, 1.0, 1.4)), "starting at 0.0"),
    (dict(lift_x=(0.4, 0.5, 0.8)), "give 4"),
    (dict(ee_q0=(0.2, 0.1, 0.6)), "give 4"),
    (dict(p_theta_negative=1.5), r"\[0, 1\]"),
    (dict(ee_vf=(-0.4, 0.0, -0.4, 0.0)), "into the box"),
    (dict(box_x0=0.7), "left"),
    (dict(box_x0_std=-0.01), ">= 0"),
    (dict(ee_t_end=0.0), "> 0"),
    (dict(duration=0.3), "exceed"),
    (dict(force_ref=math.nan), "not finite"),
])
def test_demo_params_validation(changes, match):
    with pytest.raises(ParameterError, match=match):
        DemoParams(**changes)
