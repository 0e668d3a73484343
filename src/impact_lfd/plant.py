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

import math

import mujoco
import numpy as np

from impact_lfd.errors import ParameterError, SimulationDiverged
from impact_lfd.kinematics import R_AB_step, contact_geometry
from impact_lfd.model import ACTUATOR_NAMES, build_model, dof_adr, qpos_adr
from impact_lfd.params import Params
from impact_lfd.state import BOX, NQ, THETA, Contacts, Plant, State, check_box_force, check_input, clock_times

_SKIP_VEL = mujoco.mjtStage.mjSTAGE_VEL
#: the thesis's plane (x, y) in MuJoCo's world 3-D: its x and z
_XZ = np.array([0, 2])


def _frozen_bools(*flags: bool) -> np.ndarray:
    a = np.array(flags, dtype=bool)
    a.setflags(write=False)
    return a


#: the readout's ``on_shelf`` and ``ee_alongside`` for each pair of flags (read-only, shared by every readout)
_ON_SHELF = {(a, b): _frozen_bools(False, False, a, b) for a in (False, True) for b in (False, True)}
_ALONGSIDE = {(a, b): _frozen_bools(a, b) for a in (False, True) for b in (False, True)}


def _selector(adr: np.ndarray) -> slice | np.ndarray:
    """``adr`` as a slice when it is one consecutive run (a plain copy, cheaper than fancy indexing), else itself."""
    a = np.asarray(adr)
    return slice(int(a[0]), int(a[0]) + len(a)) if np.array_equal(a, np.arange(a[0], a[0] + len(a))) else a


class MujocoPlant(Plant):
    """The task simulated by MuJoCo.

    Args:
        params: run parameters (model, departures, time stepping).
        model: an already compiled model of ``params`` (optional, for reuse).
        data: an MjData of ``model`` to read and step (optional; e.g. a dm_control
            ``Physics``'s ``data.ptr``, see :mod:`impact_lfd.env`). Its state is
            left as it is; when something else changes or steps it, call
            :meth:`invalidate` before the next :meth:`contacts`. Default: a new
            MjData, reset to the ``home`` keyframe.
    """

    name = "mujoco"

    def __init__(self, params: Params | None = None, model: mujoco.MjModel | None = None,
                 data: mujoco.MjData | None = None):
        self.params = params or Params()
        self.model = model if model is not None else build_model(self.params)
        self.data = data if data is not None else mujoco.MjData(self.model)
        self._qadr = qpos_adr(self.model)
        self._vadr = dof_adr(self.model)
        self._vadr_box = self._vadr[BOX]
        # the thesis-order state's entries of qpos, qvel (slices when the joints are contiguous and in order)
        self._qsel, self._vsel = _selector(self._qadr), _selector(self._vadr)
        self._act = np.array([mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                              for n in ACTUATOR_NAMES])
        m = self.model
        self._box_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
        self._ee_geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("ee1", "ee2")]
        self._surface_geoms = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "shelf")}
        self._substeps = self.params.sim.mj_substeps
        # mj_step's integrator, for a substep whose forward pass skips the position and velocity stages
        # (no sensors, no energy, no fwd/inv comparison in this model; otherwise always mj_step)
        integ = {mujoco.mjtIntegrator.mjINT_EULER: mujoco.mj_Euler,
                 mujoco.mjtIntegrator.mjINT_IMPLICIT: mujoco.mj_implicit,
                 mujoco.mjtIntegrator.mjINT_IMPLICITFAST: mujoco.mj_implicit}.get(m.opt.integrator)
        plain = m.nsensor == 0 and not (m.opt.enableflags & (mujoco.mjtEnableBit.mjENBL_ENERGY
                                                               | mujoco.mjtEnableBit.mjENBL_FWDINV))
        self._integrate = integ if plain else None
        # the cone is a compile-time option of build_model (an enum comparison costs ~2 us per step)
        self._elliptic = m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
        self._fresh = False
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        # views of the data's arrays (they stay valid: MjData never reallocates them)
        self._bind_views()
        # u is written into ctrl in the order of ACTUATOR_NAMES
        if len(self._act) != self.model.nu:
            raise ParameterError(f"the model has {self.model.nu} actuators; the plant drives exactly {len(self._act)}")
        self._act_order = np.argsort(self._act)
        self._act_in_order = bool(np.array_equal(self._act, np.arange(len(self._act))))
        self._applied = False
        if data is None:
            mujoco.mj_resetDataKeyframe(m, self.data, key)
            mujoco.mj_forward(m, self.data)
            self._fresh = True

    def invalidate(self) -> None:
        """The data were changed outside the plant: the next :meth:`contacts` runs ``mj_forward`` first."""
        self._fresh = False

    def _bind_views(self) -> None:
        d = self.data
        self._ctrl = d.ctrl
        self._qpos, self._qvel = d.qpos, d.qvel
        self._warnings = d.warning.number

    # -- Plant interface ----------------------------------------------------
    def reset(self, state: State) -> None:
        q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
        if q.shape != (NQ,) or qd.shape != (NQ,):
            raise ParameterError(f"state must hold q, qd of shape (7,), got {q.shape}, {qd.shape}")
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise ParameterError("initial state holds NaN or Inf")
        mujoco.mj_resetData(self.model, self.data)
        self._applied = False
        self.data.qpos[self._qadr] = q
        self.data.qvel[self._vadr] = qd
        self.data.time = float(state.t)
        mujoco.mj_forward(self.model, self.data)
        self._fresh = True

    def step(self, u: np.ndarray, f_box: np.ndarray | None = None) -> None:
        d = self.data
        t_start = d.time
        if not (type(u) is np.ndarray and u.shape == (4,) and math.isfinite(sum(u.tolist()))):
            u = check_input(u, d.time, d.qpos[self._qadr].copy(), d.qvel[self._vadr].copy())
        self._ctrl[:] = u if self._act_in_order else u[self._act_order]
        # the box joints are x_b, y_b (slides) and theta_b (hinge at the centre): qfrc_applied
        # on them is the generalized force [f_x, f_y, tau] of the thesis's coordinates
        if f_box is not None:
            d.qfrc_applied[self._vadr_box] = check_box_force(f_box, d.time)
            self._applied = True
        elif self._applied:
            d.qfrc_applied[self._vadr_box] = 0.0
            self._applied = False
        m, step = self.model, mujoco.mj_step
        n = self._substeps
        if self._fresh and self._integrate is not None:
            # the readout's mj_forward already ran the position and velocity stages at this state, and
            # they do not depend on ctrl or the applied forces: the first substep redoes only the
            # acceleration stage (with the new u) and integrates, as mj_step would (bit for bit)
            mujoco.mj_forwardSkip(m, d, _SKIP_VEL, 1)
            self._integrate(m, d)
            n -= 1
        for _ in range(n):
            step(m, d)
        self._fresh = False
        # a NaN/Inf anywhere makes the sum non-finite (Python's sum of the floats: numpy's reduction of a
        # short array costs twice as much)
        if not (math.isfinite(sum(self._qpos.tolist())) and math.isfinite(sum(self._qvel.tolist()))):
            raise SimulationDiverged("MuJoCo state became NaN/Inf", t=d.time)
        if any(self._warnings.tolist()):
            # MuJoCo has reset the data (and its time) on a bad state: report the control period's start
            names = [mujoco.mjtWarning(i).name for i, k in enumerate(d.warning.number) if k]
            raise SimulationDiverged(f"MuJoCo warnings {names} (NaN, Inf or a huge value in the state or its "
                                     "acceleration) in the control period starting at", t=t_start)

    def sample_times(self, t: float, n: int) -> list[float]:
        """:meth:`Plant.sample_times`: each MuJoCo step adds ``opt.timestep`` to ``d.time`` (``mj_advance``),
        ``sim.mj_substeps`` of them per control period; the same additions on floats."""
        return clock_times(t, n, float(self.model.opt.timestep), self._substeps)

    @property
    def state(self) -> State:
        d = self.data
        return State(d.qpos[self._qadr].copy(), d.qvel[self._vadr].copy(), float(d.time))

    def read_state(self, q_out: np.ndarray, qd_out: np.ndarray) -> float:
        d = self.data
        q_out[:] = self._qpos[self._qsel]
        qd_out[:] = self._qvel[self._vsel]
        return float(d.time)

    def contacts(self) -> Contacts:
        """Contact readout at the current state (see module docstring).

        One pass over ``d.contact``: with the elliptic cone, contact c's force
        in its own frame is ``efc_force[efc_address[c]:][:3]`` (what
        ``mj_contactForce`` copies), normal first.
        """
        m, d = self.model, self.data
        if not self._fresh:
            # contacts and forces consistent with the current qpos/qvel and ctrl
            mujoco.mj_forward(m, d)
            self._fresh = True
        q = self._qpos[self._qsel].tolist()
        qd = self._qvel[self._vsel].tolist()
        mp = self.params.model
        delta, delta_dot, on3, on4, al1, al2 = contact_geometry(q, qd, mp)
        lam_N = [0.0, 0.0, 0.0, 0.0]
        lam_T = [0.0, 0.0, 0.0, 0.0]
        ncon = d.ncon
        if ncon:
            con = d.contact
            geom = con.geom.tolist()
            adr = con.efc_address.tolist()
            elliptic = self._elliptic
            dims = con.dim.tolist() if elliptic else None
            frames = con.frame.reshape(ncon, 3, 3)
            pos = None
            efc = d.efc_force
            R = R_AB_step(q[THETA])
            dot = np.dot
            box, ee1, ee2, surf = self._box_geom, self._ee_geoms[0], self._ee_geoms[1], self._surface_geoms
            for k in range(ncon):
                g1, g2 = geom[k]
                if g2 != box or adr[k] < 0:          # not on the box, or not an active constraint
                    continue
                if elliptic:                         # the contact-frame force, as mj_contactForce copies it
                    a = adr[k]
                    f = efc[a:a + 3] if dims[k] >= 3 else np.array([efc[a], 0.0, 0.0])
                else:                                # pyramidal: let MuJoCo convert
                    f6 = np.zeros(6)
                    mujoco.mj_contactForce(m, d, k, f6)
                    f = f6[:3]
                # force on the box in world 3-D: frame^T f; the thesis plane (x, y) is MuJoCo's (x, z).
                # The 3 x 3 and 2 x 2 products stay BLAS's (f^T frame is the same dgemv as frame^T f, and
                # np.dot skips matmul's dispatch) so that the forces round as they always have: the
                # demonstrations' force ramp starts from them.
                F = dot(f, frames[k])
                Fa = F[_XZ]
                if g1 == ee1:                        # (4-3): ^B lambda_1 = R^T F = [lambda_N1, lambda_T1]
                    Fb = dot(Fa, R).tolist()        # R^T Fa
                    lam_N[0] += Fb[0]
                    lam_T[0] += Fb[1]
                elif g1 == ee2:                      # (4-3): ^B lambda_2 = [-lambda_N2, lambda_T2]
                    Fb = dot(Fa, R).tolist()        # R^T Fa
                    lam_N[1] += -Fb[0]
                    lam_T[1] += Fb[1]
                elif g1 in surf:                     # (4-8): ^A lambda = [-lambda_T, lambda_N]
                    if pos is None:
                        pos = con.pos.tolist()
                        (r00, r01), _ = R.T.tolist()
                    # the corner by the sign of the contact point's box-frame x, (R^T (p - o))_x, on floats:
                    # only its sign is used, which the product's rounding (~1e-17 m) cannot flip but at 0
                    idx = 2 if r00 * (pos[k][0] - q[0]) + r01 * (pos[k][2] - q[1]) < 0 else 3
                    fx, fz = Fa.tolist()
                    lam_N[idx] += fz
                    lam_T[idx] += -fx
        # one allocation for the four float rows (each field a row view of it)
        rows = np.array((delta, delta_dot, lam_N, lam_T))
        return Contacts(delta=rows[0], delta_dot=rows[1], lambda_N=rows[2], lambda_T=rows[3],
                        on_shelf=_ON_SHELF[on3, on4], ee_alongside=_ALONGSIDE[al1, al2])
