"""The ``dual_panda`` plant: the MuJoCo scene of :mod:`impact_lfd.dual_panda.model` behind the Plant interface.

State: MuJoCo's ``q`` (nq = 21: box free joint, then 7 joints per arm) and
``qd`` (nv = 20). Input: the 14 joint torques, arm ``l`` then ``r`` [N m].
``f_box`` (optional): a world-frame wrench ``[f (3), m (3)]`` on the box
centre; ``f_plates`` (optional, (2, 6)): world-frame wrenches on the plate
bodies (scenario disturbances and loads).

:meth:`DualPandaPlant.contacts` reports the contact forces in task terms
(:class:`PandaContacts`): per plate the wrench on the box in the plate frame
at the contact-face centre (the ``lambda`` of the lifting QP), and the box's
support forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from impact_lfd.dual_panda.model import build_model, plate_site
from impact_lfd.dual_panda.params import ARMS, DualPandaParams
from impact_lfd.errors import InputError, SimulationDiverged
from impact_lfd.state import Plant, State

__all__ = ["DualPandaPlant", "PandaContacts"]


@dataclass
class PandaContacts:
    """Contact readout of the dual-Panda scene.

    Attributes:
        wrench: shape (2, 6), per plate (``ARMS`` order) the wrench [f; m] of the plate on the box in the
            plate frame at its contact-face centre [N, N m]; f_z > 0 presses.
        n_plate: shape (2,), number of active plate-box contacts.
        support: shape (3,), the normal force of table, shelf and floor on the box [N].
        shelf_edges: shape (2,), the shelf's normal force on the box's near (box-frame x < 0) and far
            (x > 0) bottom half [N] (the two "corners" of the planar task, seen along the transport x).
        depth: shape (2,), per plate the deepest penetration of its contacts with the box [m] (0 without
            contact): the planar task's indentation delta (4-6, 4-7); > 0 means touching.
    """

    wrench: np.ndarray
    n_plate: np.ndarray
    support: np.ndarray
    shelf_edges: np.ndarray
    depth: np.ndarray | None = None

    @property
    def lambda_N(self) -> np.ndarray:
        """The plates' normal forces [N], shape (2,)."""
        return self.wrench[:, 2]

    def touching(self, f_min: float) -> np.ndarray:
        """Per plate, shape (2,) bool: in contact with a normal force above ``f_min`` [N]."""
        return (self.n_plate > 0) & (self.wrench[:, 2] > f_min)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two 3-vectors: the same products and differences per component (so the same bytes),
    without np.cross's broadcasting machinery, which costs several times the arithmetic."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


class DualPandaPlant(Plant):
    """Two torque-controlled Pandas, a box, a table and a shelf in MuJoCo."""

    name = "dual_panda"

    def __init__(self, params: DualPandaParams | None = None, model: mujoco.MjModel | None = None):
        self.params = params or DualPandaParams()
        self.model = m = model if model is not None else build_model(self.params)
        self.data = mujoco.MjData(m)
        self.nq, self.nv, self.nu = m.nq, m.nv, m.nu
        self._substeps = self.params.sim.mj_substeps
        self._plate_geoms = [m.geom(f"{a}_plate").id for a in ARMS]
        self._sites = [m.site(plate_site(a)).id for a in ARMS]
        self._support = [m.geom(n).id for n in ("table", "shelf", "floor")]
        self._box_geom = m.geom("box").id
        self._box_body = m.body("box").id
        self._plate_bodies = [m.body(f"{a}_plate").id for a in ARMS]
        self._f6 = np.zeros(6)
        mujoco.mj_forward(m, self.data)

    def reset(self, state: State) -> None:
        q, qd = np.asarray(state.q, float), np.asarray(state.qd, float)
        if q.shape != (self.nq,) or qd.shape != (self.nv,):
            raise InputError(f"dual_panda state must hold q ({self.nq},) and qd ({self.nv},), got {q.shape}, "
                             f"{qd.shape}")
        if not (np.isfinite(q).all() and np.isfinite(qd).all()):
            raise InputError("dual_panda initial state holds NaN or Inf")
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = q
        d.qvel[:] = qd
        d.time = float(state.t)
        mujoco.mj_forward(self.model, d)

    def step(self, u: np.ndarray, f_box: np.ndarray | None = None, f_plates: np.ndarray | None = None) -> None:
        d, m = self.data, self.model
        u = np.asarray(u, dtype=float)
        if u.shape != (self.nu,):
            raise InputError(f"dual_panda input must be {self.nu} joint torques [N m], got shape {u.shape}")
        if not math.isfinite(float(u.sum())):
            raise SimulationDiverged(f"dual_panda torques hold NaN/Inf: {u.tolist()}", t=d.time)
        d.ctrl[:] = u
        if f_box is not None:
            d.xfrc_applied[self._box_body] = np.asarray(f_box, dtype=float).reshape(6)
        else:
            d.xfrc_applied[self._box_body] = 0.0
        fp = np.zeros((2, 6)) if f_plates is None else np.asarray(f_plates, dtype=float).reshape(2, 6)
        for k, b in enumerate(self._plate_bodies):
            d.xfrc_applied[b] = fp[k]
        t0 = d.time
        for _ in range(self._substeps):
            mujoco.mj_step(m, d)
        if not (math.isfinite(float(d.qpos.sum())) and math.isfinite(float(d.qvel.sum()))) or d.warning.number.any():
            names = [mujoco.mjtWarning(i).name for i, k in enumerate(d.warning.number) if k]
            raise SimulationDiverged(f"MuJoCo state diverged (warnings {names}) from t = {t0:.4f} s", t=t0)

    @property
    def state(self) -> State:
        d = self.data
        return State(d.qpos.copy(), d.qvel.copy(), float(d.time))

    def read_state(self, q_out: np.ndarray, qd_out: np.ndarray) -> float:
        d = self.data
        q_out[...] = d.qpos
        qd_out[...] = d.qvel
        return float(d.time)

    def contacts(self) -> PandaContacts:
        """Contact forces at the current state (from the last step's ``efc_force``)."""
        m, d = self.model, self.data
        wrench = np.zeros((2, 6))
        n_plate = np.zeros(2, dtype=int)
        support = np.zeros(3)
        edges = np.zeros(2)
        depth = np.zeros(2)
        f6 = self._f6
        shelf = self._support[1]
        ncon = d.ncon
        if ncon:
            # each contact field read once for all contacts (a per-contact struct view costs more than
            # the arithmetic); the per-contact products below are the same numpy calls as before
            con = d.contact
            geoms = con.geom.tolist()
            adr = con.efc_address.tolist()
            frames = con.frame
            pos = con.pos
            dist = con.dist.tolist()
        box = self._box_geom
        for k in range(ncon):
            if adr[k] < 0:
                continue
            g1, g2 = geoms[k]
            if g2 != box and g1 != box:
                continue
            other = g1 if g2 == box else g2
            mujoco.mj_contactForce(m, d, k, f6)
            # force on geom2 along the frame's normal (first row); on the box
            F = frames[k].reshape(3, 3).T @ f6[:3]
            if g1 == box:
                F = -F
            if other in self._plate_geoms:
                z = self._plate_geoms.index(other)
                sid = self._sites[z]
                R = d.site_xmat[sid].reshape(3, 3)
                p = d.site_xpos[sid]
                wrench[z, :3] += R.T @ F
                wrench[z, 3:] += R.T @ _cross(pos[k] - p, F)
                n_plate[z] += 1
                depth[z] = max(depth[z], -dist[k])
            elif other in self._support:
                support[self._support.index(other)] += F[2]
                if other == shelf:
                    # which bottom half: the contact point's x in the box frame
                    Rb = d.xmat[self._box_body].reshape(3, 3)
                    xb = float(Rb[:, 0] @ (pos[k] - d.xpos[self._box_body]))
                    edges[int(xb > 0.0)] += F[2]
        return PandaContacts(wrench=wrench, n_plate=n_plate, support=support, shelf_edges=edges, depth=depth)
