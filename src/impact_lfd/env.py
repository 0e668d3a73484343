"""The task as a ``dm_env`` environment on dm_control (:func:`make_env`).

:func:`make_env` returns a :class:`dm_control.rl.control.Environment` whose
physics is a :class:`dm_control.mujoco.Physics` of the model that
:func:`impact_lfd.model.build_model` compiles for the parameters, and whose
task is a :class:`PlacementTask` (a :class:`dm_control.rl.control.Task`).

Time
    One environment step is one control period ``params.sim.dt`` (1 ms):
    ``params.sim.mj_substeps`` MuJoCo steps (the Environment's
    ``n_sub_steps``, ``mj_step`` each, ``legacy_step=False``), the action held.
    An episode ends at the step where the rollout of
    :func:`impact_lfd.rollout.rollout` would stop: ``params.sim.settle_time``
    after the ``placed`` event, at ``t_end`` (default ``params.demo.duration``)
    or when a body leaves the workspace (``sim.workspace_limit``). MuJoCo
    warnings (a diverging simulation) raise dm_control's ``PhysicsError``.

Action
    u = [u_1x, u_1y, u_2x, u_2y], the end-effector forces [N], a (4,)
    ``BoundedArray`` in [-:data:`ACTION_LIMIT`, +:data:`ACTION_LIMIT`] N (the
    model's actuators are unlimited; the bound is this module's, well above what
    the controllers command). Actions are clipped to it. A scenario's
    end-effector disturbance is added to the clipped action, its box force
    applied to the box, as in the rollout.

Observations (an ordered dict of float64 arrays, the thesis's conventions)
    ``q`` (7,) and ``qd`` (7,): [x_b, y_b, theta_b, x_1, y_1, x_2, y_2] [m, rad]
    and their rates (:data:`impact_lfd.state.Q_NAMES`); ``delta`` (4,): the
    indentations delta_1..delta_4 [m] (:func:`impact_lfd.kinematics.indentations`);
    ``lambda_N`` (4,): the normal forces [N] of MuJoCo's contacts folded into
    the thesis's four contact points (:meth:`impact_lfd.plant.MujocoPlant.contacts`,
    the same readout as the rollouts); ``mode`` (2,): the hybrid mode (i, k)
    detected by the contact-based :class:`impact_lfd.modes.ModeTracker`
    (FREE (0,0), IMPACT1 (0,1), LIFT (1,0), IMPACT2 (1,1), DONE (2,0)).

Reward
    1 at the last step of an episode that is a successful placement, 0 at every
    other step: the episode's samples form a :class:`~impact_lfd.log.RolloutLog`
    (:meth:`PlacementTask.log`) and the last step is judged with
    :func:`impact_lfd.rollout.evaluate_success`, the definition every other part
    of the package uses. A return of 1 is a success.

Discount
    1 at every step, the last included.

Resets
    ``seed`` makes a ``numpy.random.RandomState`` (dm_control's
    ``Task(random=...)``). Each reset puts the task at the scenario's initial
    state (:func:`impact_lfd.scenarios.scenario_setup`: the mean demonstrated
    initial state, perturbed as the scenario says) at rest at t = 0, plus,
    when ``init_noise`` > 0, Gaussian noise of that standard deviation [m] on
    the end effectors' positions drawn from that RandomState; the scenario's
    disturbance, if any, acts during the episode. The scenarios themselves are
    deterministic: with ``init_noise = 0`` (the default) every reset is the same.

Rendering
    ``env.physics.render(height, width, camera_id="side")`` renders through
    dm_control, which picks its OpenGL backend from ``MUJOCO_GL`` when it is
    first imported (``import impact_lfd`` sets ``MUJOCO_GL=egl`` unless it is
    set). The ``side`` camera is posed as in the videos
    (:func:`impact_lfd.render.configure_model`, visual fields only).
"""

from __future__ import annotations

import collections
import math
from typing import Any

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_env import specs

from impact_lfd.errors import InputError
from impact_lfd.log import DONE, RolloutLog
from impact_lfd.model import ACTUATOR_NAMES, build_model, dof_adr, qpos_adr
from impact_lfd.params import Params
from impact_lfd.plant import MujocoPlant
from impact_lfd.state import BOX, EE, NQ, NU

__all__ = ["ACTION_LIMIT", "OBSERVATIONS", "PlacementTask", "controller_policy", "make_env"]

#: the action bound [N] (each component of u)
ACTION_LIMIT = 1000.0
#: observation name -> shape
OBSERVATIONS = {"q": (NQ,), "qd": (NQ,), "delta": (4,), "lambda_N": (4,), "mode": (2,)}


class PlacementTask(control.Task):
    """Grasp the box at speed, lift it and place it on the shelf (see the module docstring).

    Args:
        params: run parameters.
        task: the task statistics of the demonstrations (``model.provenance["task"]``,
            :func:`impact_lfd.demos.task_statistics`).
        scenario: a registered scenario name or a :class:`~impact_lfd.scenarios.Scenario`.
        model_ref: the learned reference, for the scenarios placed from it (may be None otherwise).
        random: seed or ``numpy.random.RandomState`` of the resets.
        init_noise: standard deviation [m] of the noise on the end effectors' initial positions.
        t_end: episode length [s] (default ``params.demo.duration``).
        learned_model: the :class:`~impact_lfd.learning.LearnedModel` the task came from (kept for
            the user, e.g. to build a controller; not used by the task).

    Attributes (valid after a reset):
        detector: the :class:`~impact_lfd.modes.ModeTracker` (its ``events``, ``first_ee``, ...).
        contacts: the last :class:`~impact_lfd.state.Contacts` readout.
        mode: the last detected mode (i, k).
        success, failure: the judgement of the last step (None until the episode ends).
    """

    def __init__(self, params: Params, task: dict[str, Any], scenario="nominal", model_ref=None, *,
                 random=None, init_noise: float = 0.0, t_end: float | None = None, learned_model=None):
        from impact_lfd.registry import SCENARIOS

        # dm_control's convention (suite.base.Task): a seed or a RandomState, in ``self.random``
        self._random = random if isinstance(random, np.random.RandomState) else np.random.RandomState(random)
        if not (math.isfinite(init_noise) and init_noise >= 0):
            raise InputError(f"init_noise = {init_noise!r} [m] must be >= 0")
        self.params = params
        self.task_statistics = task
        self.scenario = SCENARIOS.get(scenario) if isinstance(scenario, str) else scenario
        self.model_ref = model_ref
        self.learned_model = learned_model
        self.init_noise = float(init_noise)
        self.t_end = float(params.demo.duration if t_end is None else t_end)
        self.detector = None
        self.contacts = None
        self.mode = None
        self.success: bool | None = None
        self.failure: str | None = None
        self._plant: MujocoPlant | None = None
        self._physics_id = None
        self._rows: list[tuple] = []
        self._disturbance = None
        self._u: np.ndarray | None = None
        self._terminal = False
        self._need_sample = False

    @property
    def random(self) -> np.random.RandomState:
        """The RandomState of the resets."""
        return self._random

    # -- the plant view of the physics (the rollouts' state and contact readout) --
    def _bind(self, physics) -> MujocoPlant:
        if self._plant is None or self._physics_id != id(physics.data.ptr):
            self._plant = MujocoPlant(self.params, physics.model.ptr, physics.data.ptr)
            self._physics_id = id(physics.data.ptr)
            m = physics.model.ptr
            self._qadr, self._vadr = qpos_adr(m), dof_adr(m)
            self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in ACTUATOR_NAMES])
        return self._plant

    # -- dm_control Task interface ------------------------------------------
    def action_spec(self, physics):
        return specs.BoundedArray(shape=(NU,), dtype=np.float64, minimum=-ACTION_LIMIT, maximum=ACTION_LIMIT,
                                  name="u")

    def observation_spec(self, physics):
        return collections.OrderedDict(
            (k, specs.Array(shape=s, dtype=np.float64, name=k)) for k, s in OBSERVATIONS.items())

    def initialize_episode(self, physics):
        from impact_lfd.registry import DETECTORS
        from impact_lfd.scenarios import scenario_setup

        self._bind(physics)
        setup = scenario_setup(self.scenario, self.task_statistics, self.model_ref, self.params)
        q0 = np.asarray(setup.q0, dtype=float).copy()
        if self.init_noise > 0:
            q0[EE] += self.random.normal(0.0, self.init_noise, size=4)
        d = physics.data.ptr
        d.qpos[self._qadr] = q0
        d.qvel[:] = 0.0
        d.time = 0.0
        self._disturbance = setup.disturbance
        self.detector = DETECTORS.get("contact")(self.params)
        self.detector.reset()
        self._rows = []
        self._u = None
        self._terminal = False
        self.success = self.failure = None
        self._need_sample = True  # read after dm_control's after_reset forward pass

    def before_step(self, action, physics):
        d = physics.data.ptr
        u = np.asarray(action, dtype=float)
        if u.shape != (NU,):
            raise InputError(f"action u must have shape ({NU},) [u_1x, u_1y, u_2x, u_2y] in N, got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise InputError(f"action u = {u.tolist()} holds NaN/Inf")
        u = np.clip(u, -ACTION_LIMIT, ACTION_LIMIT)
        box = self._vadr[BOX]
        d.qfrc_applied[box] = 0.0
        if self._disturbance is not None:
            f = np.asarray(self._disturbance(float(d.time), self.contacts), dtype=float)
            if f.shape != (NQ,):
                raise ValueError(f"a disturbance must return a (7,) generalized force, got shape {f.shape}")
            u = u + f[EE]
            if np.any(f[BOX]):
                d.qfrc_applied[box] = f[BOX]
        d.ctrl[self._act] = u
        self._u = u
        self._rows[-1][3][:] = u  # the input applied from the last sample (as the log records it)

    def after_step(self, physics):
        self._sample(physics)

    def get_observation(self, physics):
        if self._need_sample:
            self._sample(physics)
        t, q, qd, _, lam_n, _, delta, mode = self._rows[-1]
        return collections.OrderedDict(
            (("q", q.copy()), ("qd", qd.copy()), ("delta", delta.copy()), ("lambda_N", lam_n.copy()),
             ("mode", np.array(mode, dtype=np.float64))))

    def get_reward(self, physics):
        return 1.0 if (self._terminal and self.success) else 0.0

    def get_termination(self, physics):
        return 1.0 if self._terminal else None

    # -- one sample -----------------------------------------------------------
    def _sample(self, physics) -> None:
        from impact_lfd.rollout import _inside, evaluate_success

        self._need_sample = False
        plant = self._bind(physics)
        plant.invalidate()  # dm_control stepped (or reset) the data
        q, qd = np.empty(NQ), np.empty(NQ)
        t = plant.read_state(q, qd)
        c = plant.contacts()
        mode = self.detector.observe(t, q, qd, c, self._u)
        self.contacts, self.mode = c, mode
        u = np.full(NU, np.nan) if self._u is None else self._u.copy()  # overwritten by the next action
        self._rows.append((t, q, qd, u, c.lambda_N.copy(), c.lambda_T.copy(), c.delta.copy(), mode))
        dt = self.params.sim.dt
        failure = None
        if not _inside(q, self.params.sim.workspace_limit):
            failure = (f"SimulationDiverged: a body left the workspace [-{self.params.sim.workspace_limit:g}, "
                       f"{self.params.sim.workspace_limit:g}] m (sim.workspace_limit) (t = {t:.4f} s)")
        settled = mode == DONE and t >= self.detector.events["placed"] + self.params.sim.settle_time
        if failure is not None or settled or t >= self.t_end - dt / 2:
            self._terminal = True
            self.success, self.failure = evaluate_success(self.log(), self.params, failure)

    def log(self) -> RolloutLog:
        """The episode so far as a :class:`~impact_lfd.log.RolloutLog` (the last sample holds the last input)."""
        rows = self._rows
        n = len(rows)
        arr = [np.array([r[k] for r in rows], dtype=float) for k in range(7)]
        u = arr[3]
        if n and np.isnan(u[-1]).all() and self._u is not None:
            u[-1] = self._u
        det = self.detector
        return RolloutLog(t=arr[0], q=arr[1].reshape(n, NQ), qd=arr[2].reshape(n, NQ), u=u.reshape(n, NU),
                          lambda_N=arr[4].reshape(n, 4), lambda_T=arr[5].reshape(n, 4),
                          delta=arr[6].reshape(n, 4),
                          mode=np.array([r[7] for r in rows], dtype=np.int64).reshape(n, 2),
                          events=dict(det.events), first_ee=det.first_ee, first_corner=det.first_corner,
                          success=bool(self.success), failure=self.failure,
                          meta={"plant": "mujoco", "env": "dm_control", "scenario": self.scenario.name,
                                "detector": det.name})


def make_env(seed: int = 0, scenario="nominal", *, model=None, params: Params | None = None,
             init_noise: float = 0.0, t_end: float | None = None, n_demos: int = 5) -> control.Environment:
    """A ``dm_env`` environment of the task (see the module docstring for its specs, reward and resets).

    Args:
        seed: seeds the resets (``Task(random=seed)``) and, without ``model``, the demonstrations.
        scenario: a registered scenario name (``impact_lfd.registry.SCENARIOS``) or a Scenario.
        model: a :class:`~impact_lfd.learning.LearnedModel` (from ``impact-lfd learn``); its task
            statistics place the scenario. Default: learned here from ``n_demos`` demonstrations of
            ``seed`` (a few seconds), as ``impact-lfd reproduce --seed`` does.
        params: run parameters (default the model's, else ``Params()``).
        init_noise: standard deviation [m] of the noise on the end effectors' initial positions.
        t_end: episode length [s] (default ``params.demo.duration``).

    The learned model is ``env.task.learned_model`` (e.g. for
    ``impact_lfd.execution.make_controller("rs", env.task.learned_model, env.task.params)``).
    """
    from impact_lfd.render import configure_model

    if model is None:
        from impact_lfd.demos import generate_demos, task_statistics
        from impact_lfd.learning import fit_classical, learn

        params = params or Params()
        demos = generate_demos(n_demos, seed, params, progress=False)
        model = learn(demos, params, provenance={"task": task_statistics(demos, params)})
        model.classical = fit_classical(demos, params)
    if params is None:
        params = Params.from_dict(model.params) if getattr(model, "params", None) else Params()
    task_stats = (getattr(model, "provenance", None) or {}).get("task")
    if task_stats is None:
        raise InputError("this model holds no task statistics; re-run 'impact-lfd learn'")
    mj_model = build_model(params)
    configure_model(mj_model)  # the side camera and contact markers of the videos (visual only)
    physics = dm_mujoco.Physics.from_model(wrapper.MjModel(mj_model))
    task = PlacementTask(params, task_stats, scenario, model.reference(), random=seed, init_noise=init_noise,
                         t_end=t_end, learned_model=model)
    return control.Environment(physics, task, n_sub_steps=params.sim.mj_substeps, legacy_step=False)


def controller_policy(env: control.Environment, controller):
    """A policy ``time_step -> u`` that runs one of the package's controllers in ``env``.

    ``controller`` is e.g. ``impact_lfd.execution.make_controller("rs", model, params)``; it
    is called as in :func:`impact_lfd.rollout.rollout`: its ``robot`` fills a control
    context from the observed state and the task's contact readout, and it is
    given the task's mode tracker and mode. It is reset at each FIRST step.
    """
    from impact_lfd.control.context import PlanarModel

    robot = getattr(controller, "robot", None) or PlanarModel(env.task.params)
    state: dict[str, Any] = {}

    def policy(time_step) -> np.ndarray:
        task = env.task
        if time_step.first() or "ctx" not in state:
            controller.reset()
            controller.timer = None
            state["ctx"] = robot.new_context()
        obs = time_step.observation
        ctx = state["ctx"]
        robot.update(ctx, env.physics.data.time, obs["q"], obs["qd"], task.contacts)
        return controller(ctx, task.detector, task.mode)

    return policy
