"""MuJoCo plant and its contact readout in the thesis's conventions.

:class:`MujocoPlant` implements :class:`impact_lfd.state.Plant` on the model of
:func:`impact_lfd.model.build_model`. State and contacts are reported in the
thesis order ``q = [x_b, y_b, theta_b, x_1, y_1, x_2, y_2]``.

The readout folds MuJoCo's contacts into the thesis's four contact points:
every pair has the box as ``geom2``, so the force on the box of contact c is
``frame_c^T f_c``; end-effector forces are expressed in the box frame (4-3),
the floor/shelf contacts are assigned to the left (p_3) or right (p_4) corner
by the sign of their box-frame x and summed (4-8). Indentations come from the
same geometry as the ODE plant (:func:`impact_lfd.kinematics.indentations`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from impact_lfd.errors import ParameterError, SimulationDiverged
from impact_lfd.kinematics import R_AB, ee_alongside, indentations
from impact_lfd.model import ACTUATOR_NAMES, build_model, dof_adr, qpos_adr
from impact_lfd.params import Params
from impact_lfd.state import BOX, BOX_POS, NQ, NU, THETA, Contacts, Plant, State, check_box_force


class MujocoPlant(Plant):
    """The task simulated by MuJoCo.

    Args:
        params: run parameters (model, departures, time stepping).
        model: an already compiled model of ``params`` (optional, for reuse).
    """

    name = "mujoco"

    def __init__(self, params: Params | None = None, model: mujoco.MjModel | None = None):
        self.params = params or Params()
        self.model = model if model is not None else build_model(self.params)
        self.data = mujoco.MjData(self.model)
        self._qadr = qpos_adr(self.model)
        self._vadr = dof_adr(self.model)
        self._act = np.array([mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                              for n in ACTUATOR_NAMES])
        m = self.model
        self._box_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
        self._ee_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("ee1", "ee2")]
        self._surface_geoms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "shelf")}
        self._substeps = self.params.sim.mj_substeps
        self._f6 = np.zeros(6)
        self._fresh = False
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        mujoco.mj_resetDataKeyframe(m, self.data, key)
        mujoco.mj_forward(m, self.data)
        self._fresh = True

    # -- Plant interface ----------------------------------------------------
    def reset(self, state: State) -> None:
        q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
        if q.shape != (NQ,) or qd.shape != (NQ,):
            raise ParameterError(f"state must hold q, qd of shape (7,), got {q.shape}, {qd.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ParameterError("initial state holds NaN or Inf")
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._vadr] = qd
        self.data.time = float(state.t)
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True

    def step(self, u: np.ndarray, f_box: np.ndarray | None = None) -> None:
        u = np.asarray(u, dtype=float)
        if u.shape != (NU,) or not np.all(np.isfinite(u)):
            raise SimulationDiverged(f"input u must be 4 finite numbers, got {u!r}", t=self.data.time)
        d = self.data
        d.ctrl[self._act] = u
        # the box joints are x_b, y_b (slides) and theta_b (hinge at the centre): qfrc_applied
        # on them is the generalized force [f_x, f_y, tau] of the thesis's coordinates
        d.qfrc_applied[self._vadr[BOX]] = 0.0 if f_box is None else check_box_force(f_box, d.time)
        for _ in range(self._substeps):
            mujoco.mj_step(self.model, d)
        self._fresh = False
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            raise SimulationDiverged("MuJoCo state became NaN/Inf", t=d.time)
        warn = [int(w.number) for w in d.warning]
        if any(warn):
            names = [mujoco.mjtWarning(i).name for i, n in enumerate(warn) if n]
            raise SimulationDiverged(f"MuJoCo warnings {names}", t=d.time,
                                     q=d.qpos[self._qadr].copy(), qd=d.qvel[self._vadr].copy())

    @property
    def state(self) -> State:
        d = self.data
        return State(d.qpos[self._qadr].copy(), d.qvel[self._vadr].copy(), float(d.time))

    @property
    def time(self) -> float:
        return float(self.data.time)

    def contacts(self) -> Contacts:
        """Contact readout at the current state (see module docstring)."""
        m, d = self.model, self.data
        if not self._fresh:
            # contacts and forces consistent with the current qpos/qvel and ctrl
            mujoco.mj_forward(m, d)
            self._fresh = True
        q = d.qpos[self._qadr]
        qd = d.qvel[self._vadr]
        delta, delta_dot, on_shelf = indentations(q, qd, self.params.model)
        lam_N = np.zeros(4)
        lam_T = np.zeros(4)
        R = R_AB(q[THETA])
        o = q[BOX_POS]
        f6 = self._f6
        for c in range(d.ncon):
            con = d.contact[c]
            if con.geom2 != self._box_geom:
                continue
            mujoco.mj_contactForce(m, d, c, f6)
            frame = con.frame.reshape(3, 3)
            F = frame.T @ f6[:3]             # force on the box, world 3-D (x, y, z)
            Fa = np.array([F[0], F[2]])      # thesis plane (x, y) = MuJoCo (x, z)
            g1 = con.geom1
            if g1 == self._ee_geoms[0]:
                Fb = R.T @ Fa                # (4-3): ^B lambda_1 = [lambda_N1, lambda_T1]
                lam_N[0] += Fb[0]
                lam_T[0] += Fb[1]
            elif g1 == self._ee_geoms[1]:
                Fb = R.T @ Fa                # (4-3): ^B lambda_2 = [-lambda_N2, lambda_T2]
                lam_N[1] += -Fb[0]
                lam_T[1] += Fb[1]
            elif g1 in self._surface_geoms:
                pa = np.array([con.pos[0], con.pos[2]])
                idx = 2 if (R.T @ (pa - o))[0] < 0 else 3
                lam_N[idx] += Fa[1]          # (4-8): ^A lambda = [-lambda_T, lambda_N]
                lam_T[idx] += -Fa[0]
        return Contacts(delta=delta, delta_dot=delta_dot, lambda_N=lam_N, lambda_T=lam_T,
                        on_shelf=on_shelf, ee_alongside=ee_alongside(q, self.params.model))
