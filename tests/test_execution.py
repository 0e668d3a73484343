"""RS and classical execution (issue: execution) and the learning numbers on real demonstrations."""

import math

import numpy as np
import pytest

from impact_lfd.demos import generate_demos, task_statistics
from impact_lfd.execution import ClassicalController, RSController, run_execution, tracking_error
from impact_lfd.learning import diagnostics, fit_classical, learn
from impact_lfd.log import FREE, IMPACT1, IMPACT2, RolloutLog
from impact_lfd.params import Params


@pytest.fixture(scope="module")
def demos():
    return generate_demos(5, 0, Params(), progress=False)


@pytest.fixture(scope="module")
def model(demos):
    m = learn(demos, Params(), provenance={"task": task_statistics(demos)})
    m.classical = fit_classical(demos, Params())
    return m


@pytest.mark.slow
def test_learning_numbers_on_the_seed_0_demonstrations(model, demos):
    """Issue 4's numbers to reach, on the 5 demonstrations of seed 0."""
    diag = diagnostics(model, demos)
    for mode in diag["modes"].values():
        for name, s in mode["signals"].items():
            if s["unit"] == "m":
                assert s["rms_residual"] < 1e-3, name
            elif s["unit"] == "rad":
                assert s["rms_residual"] < 0.01, name
            else:
                assert s["rms_residual"] < 0.02 * s["range"], (name, s)
            assert s["velocity_error_rel"] < 0.01, (name, s)
    assert diag["boundary_issue_ratio"] > 3


@pytest.mark.slow
def test_rs_execution_succeeds_and_impact_phases_apply_exactly_u_ff(model):
    log, m = run_execution(model, "nominal", "rs")
    assert m["success"], m["failure"]
    ref = model.reference()
    for mode, i in ((IMPACT1, 0), (IMPACT2, 1)):
        idx = np.flatnonzero(log.mode_mask(mode))
        assert idx.size > 5
        for k in idx:
            np.testing.assert_array_equal(log.u[k], ref.u_ff(float(log.t[k]), i))
    # during lifting the plant's normal forces stay above lambda_N^min after the smooth-step ramp
    assert m["min_normal_force_N_mode1_after_ramp"] > Params().controller.lambda_N_min


class _Extended:
    """A 1-D reference spreading pair for the end effector x_1: mode 0 moves at v forever
    (extended), mode 1 is at rest at the demonstrated contact point (extended backwards)."""

    def __init__(self, tau, v, x0):
        self.tau, self.v, self.x0 = tau, v, x0

    def q_ref(self, t, i):
        x = self.x0 + self.v * t if i == 0 else self.x0 + self.v * self.tau
        return np.array([x, 0.0, 1.0, 0.0])

    def qd_ref(self, t, i):
        return np.array([self.v if i == 0 else 0.0, 0.0, 0.0, 0.0])


class _Classical:
    """The demonstration itself: moves at v until tau, then rests (time-indexed)."""

    domain = (0.0, 1.0)

    def __init__(self, tau, v, x0):
        self.tau, self.v, self.x0 = tau, v, x0

    def q_ref(self, t):
        q = np.zeros(7)
        q[3] = self.x0 + self.v * min(t, self.tau)
        q[5] = 1.0
        return q

    def qd_ref(self, t):
        qd = np.zeros(7)
        qd[3] = self.v if t < self.tau else 0.0
        return qd


def test_rs_error_does_not_peak_where_the_classical_error_does():
    """Impact 30 ms later than demonstrated: e(t) = alpha(t) - x(t) peaks before it, e_rs does not."""
    tau, shift, v, x0, dt = 0.3, 0.03, 0.4, 0.0, 1e-3
    t = np.arange(0.0, 0.5, dt)
    t_imp = tau + shift
    x1 = x0 + v * np.minimum(t, t_imp)
    q = np.zeros((t.size, 7))
    q[:, 3], q[:, 5] = x1, 1.0
    qd = np.zeros_like(q)
    qd[:, 3] = np.where(t < t_imp, v, 0.0)
    mode = np.array([FREE if tk < t_imp else IMPACT1 for tk in t])
    z = np.zeros((t.size, 4))
    log = RolloutLog(t=t, q=q, qd=qd, u=z, lambda_N=z, lambda_T=z, delta=z, mode=mode)
    p = Params()
    _, ep_rs, ev_rs = tracking_error(log, RSController(p, _Extended(tau, v, x0)))
    _, ep_cl, ev_cl = tracking_error(log, ClassicalController(p, _Classical(tau, v, x0)))
    free = t < t_imp
    assert np.nanmax(ev_rs[free]) < 1e-12 and np.nanmax(ep_rs[free]) < 1e-12
    assert np.nanmax(ev_cl[free]) == pytest.approx(v)
    assert np.nanmax(ep_cl[free]) == pytest.approx(v * shift, rel=0.05)
    # nothing is fed back in the impact phase
    assert np.all(np.isnan(ev_rs[~free])) and np.all(np.isnan(ev_cl[~free]))
    assert not math.isnan(ev_cl[0])


def test_execute_refuses_a_model_of_another_schema(tmp_path, capsys):
    import numpy as np

    from impact_lfd.cli import main
    from impact_lfd.io import save_npz

    bad = tmp_path / "old.npz"
    save_npz(bad, {"x": np.zeros(3)}, kind="learned_model", schema_version=99)
    rc = main(["execute", str(bad), "--out", str(tmp_path / "run.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "schema version 99" in err[0] and str(bad) in err[0]
