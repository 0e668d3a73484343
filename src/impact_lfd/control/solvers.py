"""QP solvers for the mode QPs: a direct path per solver and the portable ``qpsolvers`` path.

A solver is an object with ``solve(ws) -> x`` on a
:class:`~impact_lfd.control.modeqp.QPWorkspace`. The direct solvers keep
their state in ``ws.solver_state`` and skip every wrapper object:

* ``piqp`` (default, ``params.controller.qp_solver``): a ``piqp.DenseSolver``
  set up on the workspace's buffers at the first step and afterwards only
  updated (``preconditioner_reuse_on_update``), the floor that ``bench``
  measures;
* ``daqp``: the dual active-set solver, one call on the stacked ``[G; A]``;
* ``qpsolvers:NAME``: ``qpsolvers.solve_problem`` with any installed backend
  (the portable path; a test checks it against the direct ones).

Every answer is checked (finite, ``|A x - b|`` and ``G x - h`` within ``tol``
relative to ``1 + max |rhs|``); a failure raises
:class:`~impact_lfd.errors.QPError` with a copy of the problem, the solver's
answer, the time, the mode and the state, and the solver is set up afresh at
the next step. Never a silent zero input.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from impact_lfd.errors import InputError, QPError

__all__ = ["PiqpSolver", "DaqpSolver", "QpsolversSolver", "make_solver", "solver_names", "check_solution",
           "piqp_build"]

#: accepted constraint violation, relative to 1 + max |rhs|
TOL = 1e-6


def check_solution(ws, x: np.ndarray | None, found: bool, status: Any, ctx=None, mode=None, answer=None,
                   tol: float = TOL) -> np.ndarray:
    """Raise :class:`QPError` unless x solves the workspace's QP within ``tol``; returns x."""
    name = ws.mode_qp.name
    if not found or x is None:
        raise _fail(f"{name} QP not solved (infeasible or solver failure; status {status})", ws, answer, ctx, mode)
    if not np.isfinite(x).all():
        raise _fail(f"{name} QP returned a non-finite solution", ws, answer, ctx, mode)
    if ws.A is not None:
        res = ws.A @ x
        res -= ws.b
        err = np.abs(res).max()
        if err > tol * (1.0 + np.abs(ws.b).max()):
            raise _fail(f"{name} QP solution violates A x = b by {err:.3g}", ws, answer, ctx, mode)
    if ws.G is not None:
        res = ws.G @ x
        res -= ws.h
        err = res.max()
        if err > tol * (1.0 + np.abs(ws.h).max()):
            raise _fail(f"{name} QP solution violates G x <= h by {err:.3g}", ws, answer, ctx, mode)
    return x


def _fail(message: str, ws, answer, ctx, mode) -> QPError:
    t = None if ctx is None else ctx.t
    q = None if ctx is None else np.array(ctx.q)
    qd = None if ctx is None else np.array(ctx.qd)
    return QPError(message, problem=ws.copy_problem(), solution=answer, t=t, mode=mode, q=q, qd=qd)


class PiqpSolver:
    """``piqp.DenseSolver`` on the workspace buffers: set up once, then ``update`` + ``solve``.

    piqp's ``PIQP_SOLVED`` status already guarantees its residuals within
    ``eps_abs``/``eps_rel``; ``check=True`` recomputes them here as well
    (``check_solution``, ~8 us per step).
    """

    name = "piqp"

    def __init__(self, check: bool = False, **settings: Any):
        import piqp

        self.check = check
        self.settings = settings
        self._piqp = piqp

    def solve(self, ws, ctx=None, mode=None) -> np.ndarray:
        piqp = self._piqp
        s = ws.solver_state
        try:
            if s is None:
                s = piqp.DenseSolver()
                s.settings.verbose = False
                s.settings.preconditioner_reuse_on_update = True
                for k, v in self.settings.items():
                    setattr(s.settings, k, v)
                A = ws.A if ws.A is not None else np.zeros((0, ws.n), order="F")
                b = ws.b if ws.b is not None else np.zeros(0)
                s.setup(ws.P, ws.q, A, b, ws.G, None, ws.h)
                ws.solver_state = s
            elif ws.varying_hessian:
                s.update(P=ws.P, c=ws.q, A=ws.A, b=ws.b, h_u=ws.h)
            elif ws.G is None:
                s.update(c=ws.q, A=ws.A, b=ws.b)
            else:
                s.update(c=ws.q, A=ws.A, b=ws.b, h_u=ws.h)
            status = s.solve()
        except Exception as exc:
            ws.solver_state = None
            raise _fail(f"{ws.mode_qp.name} QP: piqp raised {type(exc).__name__}: {exc}", ws, None, ctx, mode) \
                from exc
        x = np.array(s.result.x)
        if status != piqp.PIQP_SOLVED or not math.isfinite(sum(x.tolist())):
            ws.solver_state = None
            check_solution(ws, x, status == piqp.PIQP_SOLVED, status, ctx, mode, s.result)
        if self.check:
            check_solution(ws, x, True, status, ctx, mode, s.result)
        return x


class DaqpSolver:
    """DAQP (dual active set) on the stacked constraints ``[G; A]`` (equalities flagged, sense 5)."""

    name = "daqp"

    def __init__(self, check: bool = False, **settings: Any):
        self.check = check
        self.settings = settings

    def _state(self, ws):
        s = ws.solver_state
        if s is None:
            m_in = 0 if ws.G is None else ws.G.shape[0]
            m_eq = 0 if ws.A is None else ws.A.shape[0]
            C = np.zeros((m_in + m_eq, ws.n))
            up = np.zeros(m_in + m_eq)
            lo = np.full(m_in + m_eq, -1e30)
            sense = np.zeros(m_in + m_eq, dtype=np.intc)
            sense[m_in:] = 5
            s = ws.solver_state = (C, up, lo, sense, m_in, np.ascontiguousarray(ws.P))
        return s

    def solve(self, ws, ctx=None, mode=None) -> np.ndarray:
        import daqp

        C, up, lo, sense, m_in, P = self._state(ws)
        if ws.varying_hessian:
            P[...] = ws.P
        if m_in:
            C[:m_in] = ws.G
            up[:m_in] = ws.h
        if ws.A is not None:
            C[m_in:] = ws.A
            up[m_in:] = ws.b
        try:
            x, _, exitflag, info = daqp.solve(P, ws.q, C, up, lo, sense, **self.settings)
        except Exception as exc:
            raise _fail(f"{ws.mode_qp.name} QP: daqp raised {type(exc).__name__}: {exc}", ws, None, ctx, mode) \
                from exc
        x = np.asarray(x)
        if exitflag <= 0 or not math.isfinite(sum(x.tolist())) or self.check:
            check_solution(ws, x, exitflag > 0, exitflag, ctx, mode, info)
        return x


class QpsolversSolver:
    """The portable path: ``qpsolvers.solve_problem(problem, solver=backend)``."""

    def __init__(self, backend: str = "piqp", **settings: Any):
        import qpsolvers

        if backend not in qpsolvers.available_solvers:
            raise InputError(f"qpsolvers has no solver {backend!r} here; available: "
                             f"{', '.join(sorted(qpsolvers.available_solvers))}")
        self.backend = backend
        self.name = f"qpsolvers:{backend}"
        self.settings = settings

    def solve(self, ws, ctx=None, mode=None) -> np.ndarray:
        import qpsolvers

        try:
            sol = qpsolvers.solve_problem(ws.problem(), solver=self.backend, **self.settings)
        except Exception as exc:
            raise _fail(f"{ws.mode_qp.name} QP: solver {self.backend!r} raised {type(exc).__name__}: {exc}",
                        ws, None, ctx, mode) from exc
        x = None if sol.x is None else np.array(sol.x)
        return check_solution(ws, x, bool(sol.found), sol.extras.get("status"), ctx, mode, sol)


_DIRECT = {"piqp": PiqpSolver, "daqp": DaqpSolver}


def piqp_build() -> str:
    """The build of piqp this process runs: ``avx512f``, ``avx2`` or ``generic``.

    piqp loads its AVX-512 build where the CPU has AVX-512F, else its AVX2 build; the builds round the QP
    answers differently (within the solver's tolerance), so a run's bits depend on it (``tests/golden``).
    """
    from piqp import instruction_set as isa

    return "avx512f" if isa.avx512f else "avx2" if isa.avx2 else "generic"


def solver_names() -> list[str]:
    """Valid ``--solver`` values: the direct solvers, then ``qpsolvers:NAME`` for each installed backend."""
    import qpsolvers

    return list(_DIRECT) + [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)]


def make_solver(name: str, **settings: Any):
    """A solver by name (see :func:`solver_names`)."""
    if name in _DIRECT:
        return _DIRECT[name](**settings)
    if name.startswith("qpsolvers:"):
        return QpsolversSolver(name.split(":", 1)[1], **settings)
    raise InputError(f"unknown QP solver {name!r}; valid solvers: {', '.join(solver_names())}")
