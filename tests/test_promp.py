"""ProMP basis, fit, distribution, velocity, sampling, domain (thesis 2-5 .. 2-16)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from impact_lfd.errors import DomainError, LearningError
from impact_lfd.promp import (
    LearningWarning,
    ProMP,
    fit_weights,
    rbf_basis,
    rbf_centres,
    weight_distribution,
)

H = 1e-4


def _naive(t, c, h):
    b = np.exp(-((t[:, None] - c[None]) ** 2) / (2 * h))
    db = -(t[:, None] - c[None]) / h * b
    S, dS = b.sum(1, keepdims=True), db.sum(1, keepdims=True)
    return b / S, (db * S - b * dS) / S**2          # (2-7), (2-16) literally


def _promp(D=6, Z=25, Q=3, seed=0, t_bw=0.0, t_fw=1.0, h=None):
    """A ProMP fit on D noisy-free demos generated from known weights."""
    rng = np.random.default_rng(seed)
    c = rbf_centres(Z, t_bw, t_fw)
    h = h or ((t_fw - t_bw) / (Z - 1)) ** 2
    W_true = rng.standard_normal((D, Z, Q))
    ts, xis = [], []
    for d in range(D):
        t = np.arange(t_bw, t_fw + 1e-12, 1e-3)
        ts.append(t)
        xis.append(rbf_basis(t, c, h) @ W_true[d])
    return ProMP.fit(ts, xis, Z=Z, h=h, t_bw=t_bw, t_fw=t_fw, names=[f"s{q}" for q in range(Q)]), W_true


# --------------------------------------------------------------------------
# basis


def test_centres_evenly_spread():
    c = rbf_centres(50, -0.2, 0.5)
    assert c[0] == -0.2 and c[-1] == 0.5 and c.size == 50
    np.testing.assert_allclose(np.diff(c), 0.7 / 49)
    assert rbf_centres(1, 0.0, 2.0).tolist() == [1.0]


def test_basis_matches_formula_and_is_normalized():
    c = rbf_centres(20, 0.0, 0.5)
    t = np.linspace(0, 0.5, 301)
    phi, dphi = rbf_basis(t, c, H, derivative=True)
    n_phi, n_dphi = _naive(t, c, H)
    np.testing.assert_allclose(phi, n_phi, atol=1e-13)
    np.testing.assert_allclose(dphi, n_dphi, atol=1e-9 * np.abs(n_dphi).max())
    np.testing.assert_allclose(phi.sum(1), 1.0, atol=1e-14)
    np.testing.assert_allclose(dphi.sum(1), 0.0, atol=1e-9)
    assert np.all(phi >= 0)


def test_basis_robust_far_from_all_centres():
    c = np.array([0.0, 2.0])            # with h = 1e-4 every raw b_v underflows at t = 1
    t = np.array([0.7, 1.0, 1.3])
    with np.errstate(divide="raise", invalid="raise", over="raise"):
        phi, dphi = rbf_basis(t, c, H, derivative=True)
    assert np.all(np.isfinite(phi)) and np.all(np.isfinite(dphi))
    np.testing.assert_allclose(phi.sum(1), 1.0)
    assert phi[0, 0] == pytest.approx(1.0) and phi[2, 1] == pytest.approx(1.0)
    assert phi[1, 0] == pytest.approx(0.5)          # midway: both equal


def test_basis_derivative_matches_finite_differences():
    c = rbf_centres(30, 0.0, 1.0)
    h = (1 / 29) ** 2
    t = np.linspace(0.01, 0.99, 97)
    eps = 1e-6
    _, dphi = rbf_basis(t, c, h, derivative=True)
    fd = (rbf_basis(t + eps, c, h) - rbf_basis(t - eps, c, h)) / (2 * eps)
    np.testing.assert_allclose(dphi, fd, atol=1e-6 * np.abs(dphi).max())


# --------------------------------------------------------------------------
# fitting


def test_fit_recovers_known_weights():
    p, W_true = _promp()
    np.testing.assert_allclose(p.weights, W_true, atol=1e-8)
    np.testing.assert_allclose(p.mean_w, W_true.mean(0), atol=1e-8)


def test_fit_with_thesis_hyperparameters_recovers_weights():
    # Z = 200 over [0, 2], h = 1e-4, dt = 1 ms: the thesis's mode-1 setting
    rng = np.random.default_rng(3)
    c = rbf_centres(200, 0.0, 2.0)
    t = np.arange(2001) * 1e-3
    W = rng.standard_normal((200, 2))
    with warnings.catch_warnings():
        warnings.simplefilter("error", LearningWarning)   # well-conditioned: no warning
        W_fit = fit_weights(t, rbf_basis(t, c, H) @ W, c, H)
    np.testing.assert_allclose(W_fit, W, atol=1e-8)


def test_ridge_matches_equation_2_8():
    rng = np.random.default_rng(5)
    c = rbf_centres(12, 0, 1)
    h = 0.01
    t = np.sort(rng.uniform(0, 1, 80))
    xi = rng.standard_normal((80, 2))
    lam = 0.3
    Phi = rbf_basis(t, c, h)
    # the block form of (2-8) with psi = [phi_1 I ... phi_Z I], solved (not inverted)
    Q = 2
    Psi = np.kron(Phi, np.eye(Q))
    gamma = xi.reshape(-1)
    w = np.linalg.solve(Psi.T @ Psi + lam * np.eye(Psi.shape[1]), Psi.T @ gamma)
    np.testing.assert_allclose(fit_weights(t, xi, c, h, lam).reshape(-1), w, atol=1e-10)


def test_ill_conditioned_fit_warns():
    c = rbf_centres(100, 0.0, 0.35)
    t = np.arange(351) * 1e-3
    with pytest.warns(LearningWarning, match="ill-conditioned"):
        fit_weights(t, np.sin(t), c, H)


def test_fit_bad_input():
    c = rbf_centres(5, 0, 1)
    t = np.linspace(0, 1, 11)
    x = np.sin(t)
    x[3] = math.nan
    with pytest.raises(LearningError, match="NaN"):
        fit_weights(t, x, c, 0.01)
    with pytest.raises(LearningError, match="lambda_reg"):
        fit_weights(t, np.sin(t), c, 0.01, -1.0)
    with pytest.raises(LearningError, match="no data"):
        fit_weights(t[:0], np.zeros((0, 1)), c, 0.01)
    with pytest.raises(LearningError):
        fit_weights(t, np.zeros((5, 1)), c, 0.01)
    kw = dict(names=["a"], t_bw=0.0, t_fw=1.0, h=0.01, Z=5)
    with pytest.raises(LearningError, match="Z"):
        ProMP.fit([t], [np.sin(t)], **{**kw, "Z": 0})
    with pytest.raises(LearningError, match="h"):
        ProMP.fit([t], [np.sin(t)], **{**kw, "h": 0.0})
    with pytest.raises(LearningError, match="t_bw"):
        ProMP.fit([t], [np.sin(t)], **{**kw, "t_bw": 1.0, "t_fw": 0.5})
    with pytest.raises(LearningError, match="at least one"):
        ProMP.fit([], [], **kw)
    with pytest.raises(LearningError, match="outside the domain"):
        ProMP.fit([t + 0.5], [np.sin(t)], **kw)


# --------------------------------------------------------------------------
# distribution


def test_weight_distribution_1_over_D():
    rng = np.random.default_rng(0)
    W = rng.standard_normal((4, 3, 2))
    mu, S = weight_distribution(W)
    np.testing.assert_allclose(mu, W.mean(0))
    np.testing.assert_allclose(S, np.cov(W.reshape(4, -1).T, bias=True), atol=1e-14)


def test_covariances_symmetric_psd():
    p, _ = _promp()
    assert np.array_equal(p.cov_w, p.cov_w.T)
    ev = np.linalg.eigvalsh(p.cov_w)
    assert ev.min() >= -1e-10 * ev.max()
    t = np.linspace(0, 1, 23)
    C = p.cov(t)
    assert C.shape == (23, 3, 3)
    np.testing.assert_array_equal(C, C.transpose(0, 2, 1))
    for Ct in C:
        assert np.linalg.eigvalsh(Ct).min() >= -1e-10 * max(1.0, np.abs(Ct).max())
    np.testing.assert_allclose(p.var(t), np.diagonal(C, axis1=1, axis2=2), atol=1e-12)
    np.testing.assert_allclose(p.std(0.5), np.sqrt(np.diag(p.cov(0.5))), atol=1e-12)
    # (2-14) literally, with psi = [phi_1 I ... phi_Z I]
    phi = rbf_basis(np.array([0.37]), p.centres, p.h)[0]
    psi = np.kron(phi[None, :], np.eye(3))
    np.testing.assert_allclose(p.cov(0.37), psi @ p.cov_w @ psi.T, atol=1e-12)
    np.testing.assert_allclose(p.mean(0.37), psi @ p.mean_w.reshape(-1), atol=1e-12)


def test_trajectory_covariance_matches_demo_spread():
    p, W_true = _promp()
    t = np.linspace(0, 1, 11)
    demos = np.einsum("tz,dzq->dtq", rbf_basis(t, p.centres, p.h), W_true)
    np.testing.assert_allclose(p.var(t), demos.var(axis=0), atol=1e-8)


def test_velocity_matches_finite_differences():
    p, _ = _promp(t_bw=-0.2, t_fw=0.5, Z=50, h=H)
    t = np.linspace(-0.19, 0.49, 137)
    eps = 1e-7
    fd = (p.mean(t + eps) - p.mean(t - eps)) / (2 * eps)
    v = p.velocity(t)
    np.testing.assert_allclose(v, fd, atol=1e-5 * np.abs(v).max())
    assert p.velocity(0.1).shape == (3,)
    # velocity std vs. the spread of the demos' velocities
    dphi = rbf_basis(t, p.centres, p.h, derivative=True)[1]
    vd = np.einsum("tz,dzq->dtq", dphi, p.weights)
    np.testing.assert_allclose(p.velocity_std(t), vd.std(axis=0), rtol=1e-6, atol=1e-9)


def test_single_demo_zero_covariance_and_warning():
    t = np.linspace(0, 1, 101)
    with pytest.warns(LearningWarning, match="D = 1"):
        p = ProMP.fit([t], [np.stack([np.sin(t), np.cos(t)], 1)], Z=10, h=0.01, t_bw=0, t_fw=1,
                      names=["a", "b"])
    assert np.all(p.cov_w == 0) and np.all(p.std(t) == 0)
    s = p.sample(0.5, np.random.default_rng(0), 3)
    np.testing.assert_allclose(s, np.repeat(p.mean(0.5)[None], 3, 0), atol=1e-14)


def test_single_basis_function_is_constant():
    t = np.linspace(0, 1, 51)
    with pytest.warns(LearningWarning):
        p = ProMP.fit([t], [2 + 0 * t], Z=1, h=1e-4, t_bw=0, t_fw=1, names=["c"])
    np.testing.assert_allclose(p.mean(t)[:, 0], 2.0)
    np.testing.assert_allclose(p.velocity(t)[:, 0], 0.0)


# --------------------------------------------------------------------------
# domain


def test_domain_errors():
    p, _ = _promp(t_bw=-0.2, t_fw=0.5, Z=20, h=1e-3)
    p.mean(-0.2)
    p.mean(0.5)
    p.mean(0.5 + 1e-15)                         # float round-off at the end is accepted
    for t in (-0.2001, 0.50001, 10.0, math.nan):
        for f in (p.mean, p.velocity, p.cov, p.std, p.basis):
            with pytest.raises(DomainError, match=r"outside this ProMP's domain \[-0.2, 0.5\]"):
                f(t)
    with pytest.raises(DomainError):
        p.mean(np.array([0.0, 0.1, 0.6]))
    with pytest.raises(DomainError):
        p.sample(np.array([0.0, -1.0]), np.random.default_rng(0))
    with pytest.raises(DomainError):
        p.evaluator().evaluate(0.6)
    assert issubclass(DomainError, LearningError)


# --------------------------------------------------------------------------
# sampling, fast path, serialization


def test_sampling_reproducible_and_consistent():
    p, _ = _promp(D=8)
    t = np.linspace(0, 1, 7)
    a = p.sample(t, np.random.default_rng(11), 5)
    b = p.sample(t, np.random.default_rng(11), 5)
    assert a.shape == (5, 7, 3)
    np.testing.assert_array_equal(a, b)
    assert p.sample(0.3, np.random.default_rng(1), 2).shape == (2, 3)
    s = p.sample(t, np.random.default_rng(2), 20000)
    np.testing.assert_allclose(s.mean(0), p.mean(t), atol=6 * p.std(t).max() / math.sqrt(20000) + 1e-12)
    np.testing.assert_allclose(s.var(0), p.var(t), rtol=0.08, atol=1e-12)
    with pytest.raises(TypeError):
        p.sample(t, 3)
    # a ProMP with an arbitrary (non-weight) covariance samples through eigh
    q = ProMP(p.mean_w, p.cov_w.copy(), p.centres, p.h, p.t_bw, p.t_fw, p.names)
    sq = q.sample(t, np.random.default_rng(2), 20000)
    np.testing.assert_allclose(sq.var(0), p.var(t), rtol=0.08, atol=1e-12)


def test_scalar_evaluator_matches_vectorized():
    p, _ = _promp(t_bw=0.0, t_fw=2.0, Z=200, h=H, D=3)
    ev = p.evaluator()
    for t in np.linspace(0, 2, 41):
        m, v = ev.evaluate(float(t))
        np.testing.assert_allclose(m, p.mean(t), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(v, p.velocity(t), rtol=1e-10, atol=1e-9)


def test_the_memo_gives_the_bytes_the_computation_gives(monkeypatch):
    """A time evaluated before is copied from the ProMP's memo (shared by its evaluators): the same bytes as
    computing it, every time; a time outside the domain still raises."""
    import impact_lfd.promp as P

    p, _ = _promp(t_bw=0.0, t_fw=2.0, Z=200, h=H, D=3)
    ts = [float(t) for t in np.linspace(0, 2, 41)]
    monkeypatch.setattr(P, "MEMO_MAX", 0)                   # no memo: every call computes
    cold = p.evaluator()
    want = [tuple(x.copy() for x in cold.evaluate(t)) for t in ts]
    monkeypatch.setattr(P, "MEMO_MAX", 50_000)
    a, b = p.evaluator(), p.evaluator()
    calls = []
    monkeypatch.setattr(P.ScalarEvaluator, "_compute", lambda self, t, f=P.ScalarEvaluator._compute:
                        (calls.append(t), f(self, t))[1])
    for ev in (a, b, a):                                    # a fills the memo, b and a again read it
        for t, (m, v) in zip(ts, want, strict=True):
            got = ev.evaluate(t)
            assert got[0].tobytes() == m.tobytes() and got[1].tobytes() == v.tobytes()
    assert calls == ts                                      # computed once per time, by a
    with pytest.raises(DomainError):
        b.evaluate(2.5)
    q, _ = _promp(t_bw=0.0, t_fw=2.0, Z=200, h=H, D=3)      # another ProMP has its own memo
    q.evaluator().evaluate(ts[3])
    assert calls[-1] == ts[3] and len(calls) == len(ts) + 1


def _clock(dt):
    def clock(t, n):
        out = [t]
        for _ in range(n - 1):
            t = t + dt
            out.append(t)
        return out
    return clock


def test_evaluating_ahead_on_a_clock_gives_the_bytes_of_lone_evaluations(monkeypatch):
    """With a clock, a memo miss evaluates the next PREFETCH sample times in one batch: each time gets the
    bytes a lone evaluation gives, the batch covers the times the clock names (inside the domain only),
    and the later times are memo hits."""
    import impact_lfd.promp as P

    for Z in (50, 200):
        p, _ = _promp(t_bw=0.0, t_fw=2.0, Z=Z, h=H, D=3)
        ts = _clock(1e-3)(0.0, 2001)
        monkeypatch.setattr(P, "MEMO_MAX", 0)
        lone = p.evaluator()
        want = [tuple(x.copy() for x in lone.evaluate(t)) for t in ts]
        monkeypatch.setattr(P, "MEMO_MAX", 50_000)
        P.clear_memo()
        ev = p.evaluator()
        ev.set_clock(_clock(1e-3))
        computed = []
        monkeypatch.setattr(P.ScalarEvaluator, "_compute", lambda self, t, f=P.ScalarEvaluator._compute,
                            log=computed: (log.append(t), f(self, t))[1])
        for t, (m, v) in zip(ts, want, strict=True):
            got = ev.evaluate(t)
            assert got[0].tobytes() == m.tobytes() and got[1].tobytes() == v.tobytes(), t
        assert computed == [] and ev.clock is not None           # all from the batches, the clock kept
        assert len(P._MEMO[p]) == len([t for t in ts if t <= p.t_fw + 1e-9])
        monkeypatch.undo()


def test_a_wrong_clock_is_dropped_and_changes_no_value():
    """A clock whose times the caller does not ask at: the first miss inside its batch's span drops it;
    every value is still the lone evaluation's (a clock costs time, never a value)."""
    import impact_lfd.promp as P

    p, _ = _promp(t_bw=0.0, t_fw=2.0, Z=200, h=H, D=3)
    P.clear_memo()
    ref = p.evaluator()
    ts = [0.1 + 1e-3 * k + 1e-7 for k in range(50)]               # off the clock's grid below
    want = [tuple(x.copy() for x in ref.evaluate(t)) for t in ts]
    P.clear_memo()
    ev = p.evaluator()
    ev.set_clock(_clock(1e-3))
    ev.evaluate(0.1)                                              # on the clock: a batch from 0.1
    assert ev.clock is not None
    for t, (m, v) in zip(ts, want, strict=True):
        got = ev.evaluate(t)
        assert got[0].tobytes() == m.tobytes() and got[1].tobytes() == v.tobytes()
    assert ev.clock is None
    # a clock set again (the next rollout) starts afresh: a cleared memo, asked inside the last batch's span
    P.clear_memo()
    ev.set_clock(_clock(1e-3))
    ev.evaluate(0.1)
    P.clear_memo()
    ev.set_clock(_clock(1e-3))
    ev.evaluate(0.105)
    assert ev.clock is not None and len(P._MEMO[p]) == P.PREFETCH
    none = p.evaluator()                                          # a plant that cannot say: no clock
    none.set_clock(lambda t, n: None)
    np.testing.assert_array_equal(none.evaluate(0.37)[0], ref.evaluate(0.37)[0])
    assert none.clock is None


def test_the_shift_on_floats_is_the_array_minimum():
    """_compute's shift, found on floats at the centres around t, is e.min() of (t - c)^2 to the bit: at
    random times, at the centres and one ulp either side of them, and at the ends of the domain."""
    p, _ = _promp(t_bw=0.0, t_fw=2.0, Z=200, h=H, D=3)
    ev = p.evaluator()
    c = p.centres
    rng = np.random.default_rng(5)
    ts = np.concatenate([rng.uniform(0.0, 2.0, 5000), c, np.nextafter(c, -1.0), np.nextafter(c, 3.0), [0.0, 2.0]])
    for t in ts.tolist():
        d = t - c
        e = d * d
        assert ev._min_sq(t, e) == float(e.min())
    # centres that do not ascend fall back to the reduction
    q = ProMP(p.mean_w[::-1], None, c[::-1], p.h, p.t_bw, p.t_fw, p.names, weights=p.weights[:, ::-1])
    assert q.evaluator()._cl is None
    np.testing.assert_allclose(q.evaluator().evaluate(0.3)[0], p.mean(0.3), rtol=1e-12, atol=1e-12)


def test_arrays_round_trip_exactly():
    p, _ = _promp()
    arrays, info = p.to_arrays("x_")
    assert "x_cov_w" not in arrays and info["cov_from_weights"]   # recomputed from the weights
    q = ProMP.from_arrays(arrays, info, "x_")
    for k in ("mean_w", "cov_w", "centres", "weights"):
        assert np.array_equal(getattr(p, k), getattr(q, k))
    # an explicitly given covariance is stored
    r = ProMP(p.mean_w, 2 * p.cov_w, p.centres, p.h, p.t_bw, p.t_fw, p.names)
    arrays, info = r.to_arrays("y_")
    assert "y_cov_w" in arrays and not info["cov_from_weights"]
    r2 = ProMP.from_arrays(arrays, info, "y_")
    assert r2.weights is None and np.array_equal(r2.cov_w, r.cov_w)
    np.testing.assert_array_equal(r2.std(0.4), r.std(0.4))
    np.testing.assert_allclose(r.var(0.4), 2 * p.var(0.4), rtol=1e-10)


def test_with_mean_has_zero_covariance():
    p, _ = _promp()
    r = p.with_mean(p.weights[2])
    np.testing.assert_allclose(r.mean(0.3), rbf_basis(0.3, p.centres, p.h)[0] @ p.weights[2], atol=1e-14)
    assert np.all(r.std(np.linspace(0, 1, 5)) == 0)
    s = r.sample(0.3, np.random.default_rng(0), 2)
    np.testing.assert_array_equal(s[0], s[1])


def test_promp_construction_checks():
    p, _ = _promp()
    with pytest.raises(LearningError, match="cov_w"):
        ProMP(p.mean_w, np.eye(3), p.centres, p.h, p.t_bw, p.t_fw, p.names)
    with pytest.raises(LearningError, match="unique"):
        ProMP(p.mean_w, p.cov_w, p.centres, p.h, p.t_bw, p.t_fw, ("a", "a", "b"))
    with pytest.raises(LearningError, match="no signal"):
        p.index("zz")
    assert p.index("s1") == 1 and p.D == 6 and p.domain == (0.0, 1.0)


def test_second_derivative_of_the_mean_matches_finite_differences():
    """ProMP.acceleration (the basis's second derivative) against central differences of the velocity."""
    from impact_lfd.promp import ProMP, rbf_centres

    rng = np.random.default_rng(3)
    c = rbf_centres(20, 0.0, 1.0)
    W = rng.standard_normal((20, 2))
    pm = ProMP(W, None, c, 2e-3, 0.0, 1.0, ("a", "b"), W[None])
    t = np.linspace(0.1, 0.9, 17)
    h = 1e-6
    fd = (pm.velocity(t + h) - pm.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(pm.acceleration(t), fd, rtol=1e-5, atol=1e-5 * np.abs(fd).max())
    np.testing.assert_allclose(pm.acceleration(0.5), pm.acceleration(np.array([0.5]))[0])
