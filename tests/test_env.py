"""il.make_env: the dm_control environment of the task, driven by the RS controller to a placement."""

import dm_env
import numpy as np
import pytest
from dm_control.rl import control
from dm_env import specs

import impact_lfd as il
from impact_lfd.env import ACTION_LIMIT, OBSERVATIONS, controller_policy, make_env
from impact_lfd.execution import make_controller, run_execution
from impact_lfd.log import DONE, FREE
from impact_lfd.params import Params


def _drive(env, controller):
    """Run one episode with ``controller``; returns (rewards, discounts, last time step)."""
    policy = controller_policy(env, controller)
    ts = env.reset()
    rewards, discounts = [], []
    while not ts.last():
        ts = env.step(policy(ts))
        rewards.append(ts.reward)
        discounts.append(ts.discount)
    return np.array(rewards), np.array(discounts), ts


def test_exported():
    assert "make_env" in il.__all__ and callable(il.make_env)


def test_specs_and_timing(seed0_model):
    env = make_env(model=seed0_model)
    assert isinstance(env, dm_env.Environment) and isinstance(env, control.Environment)
    assert isinstance(env.task, control.Task)
    a = env.action_spec()
    assert isinstance(a, specs.BoundedArray) and a.shape == (4,)
    np.testing.assert_array_equal(a.minimum, -ACTION_LIMIT)
    np.testing.assert_array_equal(a.maximum, ACTION_LIMIT)
    obs_spec = env.observation_spec()
    assert {k: v.shape for k, v in obs_spec.items()} == OBSERVATIONS
    p = Params()
    assert env.control_timestep() == pytest.approx(p.sim.dt)
    assert env.physics.timestep() == pytest.approx(p.sim.dt / p.sim.mj_substeps)
    ts = env.reset()
    assert ts.first()
    for k, v in ts.observation.items():
        obs_spec[k].validate(v)
    np.testing.assert_array_equal(ts.observation["q"], seed0_model.provenance["task"]["q0_mean"])
    np.testing.assert_array_equal(ts.observation["qd"], 0.0)
    assert tuple(ts.observation["mode"]) == FREE
    ts = env.step(np.zeros(4))
    assert ts.mid() and ts.reward == 0.0 and ts.discount == 1.0
    assert env.physics.data.time == pytest.approx(p.sim.dt)


@pytest.mark.parametrize("scenario", ["nominal", "disturbed"])
def test_rs_reaches_a_placement_as_the_rollout_does(seed0_model, scenario):
    params = Params()
    env = make_env(scenario=scenario, model=seed0_model, params=params)
    rewards, discounts, last = _drive(env, make_controller("rs", seed0_model, params))
    assert last.last() and last.reward == 1.0 and rewards.sum() == 1.0  # 1 at the placement, else 0
    np.testing.assert_array_equal(discounts, 1.0)
    assert tuple(last.observation["mode"]) == DONE and env.task.success
    # the same closed loop as impact_lfd.rollout (same physics steps, readout, tracker): the same bits
    log = env.task.log()
    ref, _ = run_execution(seed0_model, scenario, "rs", "mujoco", params)
    assert ref.success
    for k in ("t", "q", "qd", "u", "lambda_N", "lambda_T", "delta", "mode"):
        np.testing.assert_array_equal(getattr(log, k), getattr(ref, k), err_msg=k)
    assert log.events == ref.events
    assert np.abs(log.u).max() < ACTION_LIMIT


def test_seeded_resets(seed0_model):
    q0 = np.array(seed0_model.provenance["task"]["q0_mean"])
    first = [make_env(seed=s, model=seed0_model, init_noise=0.005).reset().observation["q"] for s in (3, 3, 4)]
    np.testing.assert_array_equal(first[0], first[1])
    assert not np.array_equal(first[0], first[2])
    np.testing.assert_array_equal(first[0][:3], q0[:3])        # the noise is on the end effectors only
    env = make_env(seed=3, model=seed0_model, init_noise=0.005)
    a, b = env.reset().observation["q"], env.reset().observation["q"]
    assert not np.array_equal(a, b)                              # each reset draws anew
    # the scenario's perturbation is applied at the reset
    off = make_env(scenario="offset", model=seed0_model).reset().observation["q"]
    np.testing.assert_allclose(off[3:] - q0[3:], (-0.02, 0.02, 0.015, -0.015), atol=1e-12)


def test_default_env_learns_from_its_seed():
    env = il.make_env(seed=0)
    assert env.task.learned_model is not None
    assert env.reset().observation["q"].shape == (7,)


def test_offscreen_render(seed0_model):
    from impact_lfd import render
    from impact_lfd.errors import RenderUnavailable

    try:
        render.check_gl()
    except RenderUnavailable as e:
        pytest.skip(f"no OpenGL context for offscreen rendering: {e}")
    env = make_env(model=seed0_model)
    env.reset()
    img = env.physics.render(height=120, width=160, camera_id="side")
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 50  # not blank
