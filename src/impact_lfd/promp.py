"""Probabilistic Movement Primitives (thesis section 2-2, eqs. 2-5 .. 2-16).

A Q-dimensional trajectory is approximated with Z normalized Gaussian radial
basis functions (2-7) whose centres are spread evenly over ``[t_bw, t_fw]``::

    xi(t) = psi(t) w,   psi(t) = [phi_1(t) I  ...  phi_Z(t) I]        (2-5, 2-6)

Because of that block structure the flat weight vector ``w`` (length Z Q)
is stored as a matrix ``W`` of shape (Z, Q) with ``w = W.reshape(-1)``
(``w[z * Q + q] = W[z, q]``), and ``psi(t) w = Phi(t) @ W`` where ``Phi`` is the
(n_t, Z) basis matrix. Every dimension is fit with the same ``Phi``.

Numerics:

* The basis is normalized after subtracting, per time point, the largest
  exponent; with ``h = 1e-4`` a point a few tenths of a second away from every
  centre would otherwise make all ``b_v`` underflow to 0 (0/0).
* The derivative (2-16) is evaluated as
  ``phi_v * (-(t - c_v)/h + sum_z phi_z (t - c_z)/h)``, algebraically equal to
  (2-16) and free of underflow.
* The per-demonstration fit (2-8) is a (ridge-)least-squares solve with
  :func:`numpy.linalg.lstsq` on ``[Phi; sqrt(lambda_reg) I]``, never an explicit
  inverse; a :class:`LearningWarning` is issued when the normal matrix
  ``Phi^T Phi + lambda_reg I`` has a condition number above
  :data:`COND_WARN`.
* Evaluation outside ``[t_bw, t_fw]`` raises :class:`DomainError`; nothing is
  extrapolated.
"""

from __future__ import annotations

import math
import warnings
import weakref
from bisect import bisect_left
from collections.abc import Sequence

import numpy as np

from impact_lfd.errors import DomainError, LearningError

#: condition number of ``Phi^T Phi + lambda_reg I`` above which a fit warns
COND_WARN = 1e10
#: relative tolerance on the domain ends (a few ulps of float round-off)
_DOMAIN_RTOL = 1e-12


class LearningWarning(UserWarning):
    """A fit is ill-conditioned, or the weight covariance is degenerate (D = 1)."""


# --------------------------------------------------------------------------
# basis functions


def rbf_centres(Z: int, t_bw: float, t_fw: float) -> np.ndarray:
    """Z centres evenly spread over ``[t_bw, t_fw]`` (both ends included).

    With ``Z = 1`` the single centre is the midpoint (the normalized basis is
    then the constant 1 anyway).
    """
    _check_hyper(Z, 1.0, t_bw, t_fw)
    if int(Z) == 1:
        return np.array([0.5 * (t_bw + t_fw)])
    return np.linspace(float(t_bw), float(t_fw), int(Z))


def rbf_basis(t, centres: np.ndarray, h: float, *, derivative: bool = False, second: bool = False):
    """Normalized Gaussian basis (2-7) and optionally its first (2-16) and second time derivatives.

    With ``g_v = (t - c_v) / h`` and ``G = sum_z phi_z g_z``: ``dphi_v = phi_v (G - g_v)``
    (2-16) and, differentiating once more (``dg_v/dt = 1/h``),
    ``ddphi_v = dphi_v (G - g_v) + phi_v sum_z dphi_z g_z``.

    Args:
        t: time(s) [s], scalar or shape (n_t,).
        centres: RBF centres c_v, shape (Z,).
        h: width parameter [s^2] (> 0).
        derivative: also return dPhi.
        second: also return ddPhi (implies ``derivative``).

    Returns:
        ``Phi`` of shape (n_t, Z) (rows sum to 1), and ``dPhi`` [1/s] and
        ``ddPhi`` [1/s^2] of the same shape when asked for. No domain check is made here.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    c = np.asarray(centres, dtype=float)
    d = t[:, None] - c[None, :]                       # t - c_v
    e = -(d * d) / (2.0 * h)
    e -= e.max(axis=1, keepdims=True)                 # no underflow to 0/0
    b = np.exp(e)
    phi = b / b.sum(axis=1, keepdims=True)
    if not (derivative or second):
        return phi
    g = d / h                                         # -b'_v / b_v
    dphi = phi * (np.sum(phi * g, axis=1, keepdims=True) - g)
    if not second:
        return phi, dphi
    ddphi = dphi * (np.sum(phi * g, axis=1, keepdims=True) - g) + phi * np.sum(dphi * g, axis=1, keepdims=True)
    return phi, dphi, ddphi


def _check_hyper(Z, h, t_bw, t_fw) -> None:
    if isinstance(Z, bool) or not isinstance(Z, (int, np.integer)) or int(Z) < 1:
        raise LearningError(f"number of basis functions Z = {Z!r} must be an integer >= 1")
    if not (isinstance(h, (int, float, np.floating)) and math.isfinite(h) and h > 0):
        raise LearningError(f"RBF width h = {h!r} must be a finite number > 0 [s^2]")
    for name, v in (("t_bw", t_bw), ("t_fw", t_fw)):
        if not (isinstance(v, (int, float, np.floating)) and math.isfinite(v)):
            raise LearningError(f"{name} = {v!r} must be a finite time [s]")
    if not t_bw < t_fw:
        raise LearningError(f"t_bw = {t_bw} must be < t_fw = {t_fw}: the ProMP's time domain is empty")


# --------------------------------------------------------------------------
# fitting (2-8, 2-10, 2-11)


def fit_weights(t: np.ndarray, xi: np.ndarray, centres: np.ndarray, h: float,
                lambda_reg: float = 0.0, *, what: str = "fit") -> np.ndarray:
    """Least-squares weights (2-8) of one demonstration.

    Solves ``min ||Phi W - xi||^2 + lambda_reg ||W||^2`` column by column
    (one column per dimension, the same ``Phi`` for all) with
    :func:`numpy.linalg.lstsq`; equal to ``(Psi^T Psi + lambda I)^-1 Psi^T gamma``.

    Args:
        t: sample times s_a, shape (L,).
        xi: samples, shape (L, Q) (or (L,) for Q = 1).
        centres, h: the basis.
        lambda_reg: ridge parameter (>= 0).
        what: name used in warnings and errors.

    Returns:
        W, shape (Z, Q).

    Warns:
        LearningWarning: if ``cond(Phi^T Phi + lambda I) > COND_WARN``.
    """
    t = np.asarray(t, dtype=float)
    xi = np.asarray(xi, dtype=float)
    if xi.ndim == 1:
        xi = xi[:, None]
    if t.ndim != 1 or xi.shape[0] != t.shape[0]:
        raise LearningError(f"{what}: {t.shape[0]} time values but data of shape {xi.shape}")
    if t.shape[0] == 0:
        raise LearningError(f"{what}: no data points")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xi))):
        raise LearningError(f"{what}: data contains NaN or Inf")
    if not (math.isfinite(lambda_reg) and lambda_reg >= 0):
        raise LearningError(f"{what}: lambda_reg = {lambda_reg!r} must be >= 0")
    Z = len(centres)
    A = rbf_basis(t, centres, h)
    B = xi
    if lambda_reg > 0:
        A = np.vstack([A, math.sqrt(lambda_reg) * np.eye(Z)])
        B = np.vstack([xi, np.zeros((Z, xi.shape[1]))])
    W, _, rank, sv = np.linalg.lstsq(A, B, rcond=None)
    # singular values of A over all Z columns (lstsq returns min(L, Z) of them)
    if rank < Z or sv.size < Z:
        cond = math.inf
    else:
        cond = float(sv[0] / sv[-1]) ** 2
    if not cond <= COND_WARN:
        warnings.warn(f"{what}: ill-conditioned least-squares fit, cond(Psi^T Psi + lambda I) = {cond:.3g} "
                      f"(rank {rank} of Z = {Z}, {t.shape[0]} points); use fewer basis functions, "
                      "a larger h or lambda_reg > 0", LearningWarning, stacklevel=2)
    return W


def weight_distribution(weights: np.ndarray, *, what: str = "ProMP",
                        warn: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Mean (2-10) and covariance (2-11, 1/D normalization) of per-demo weights.

    Args:
        weights: shape (D, Z, Q).

    Returns:
        ``mean_w`` (Z, Q) and ``cov_w`` (Z Q, Z Q) over the flat ``w``.

    Warns:
        LearningWarning: when D = 1 (the covariance is zero) and ``warn``.
    """
    Wd = _check_weights(weights, what)
    D = Wd.shape[0]
    mean_w = Wd.mean(axis=0)
    dev = (Wd - mean_w).reshape(D, -1)
    cov_w = dev.T @ dev
    cov_w += cov_w.T                                  # exactly symmetric
    cov_w *= 0.5 / D
    if D == 1 and warn:
        warnings.warn(f"{what}: only one demonstration (D = 1); the weight covariance is zero",
                      LearningWarning, stacklevel=2)
    return mean_w, cov_w


def _check_weights(weights, what: str) -> np.ndarray:
    Wd = np.asarray(weights, dtype=float)
    if Wd.ndim != 3 or Wd.shape[0] < 1:
        raise LearningError(f"{what}: weights must have shape (D >= 1, Z, Q), got {Wd.shape}")
    return Wd


# --------------------------------------------------------------------------
# the ProMP


class ProMP:
    """A trajectory distribution N(mu_xi(t), Sigma_xi(t)) (2-12 .. 2-15).

    Args / attributes:
        mean_w: weight mean mu_w as (Z, Q) (flat ``w = mean_w.reshape(-1)``).
        cov_w: weight covariance Sigma_w, (Z Q, Z Q), flat index ``z * Q + q``;
            pass None to use (2-11) of ``weights`` (computed when first read;
            ``var``/``std``/``cov``/``sample`` then use the exact low-rank
            factor ``(w^d - mu_w) / sqrt(D)`` and never build the matrix).
        centres: RBF centres, (Z,) [s].
        h: RBF width [s^2].
        t_bw, t_fw: the time domain [s]; evaluation outside it raises DomainError.
        names: signal names, length Q.
        weights: per-demonstration weights w^d as (D, Z, Q), or None.
    """

    def __init__(self, mean_w, cov_w, centres, h: float, t_bw: float, t_fw: float,
                 names: Sequence[str], weights=None):
        self.mean_w = np.asarray(mean_w, dtype=float)
        self.centres = np.asarray(centres, dtype=float)
        self.h = float(h)
        self.t_bw = float(t_bw)
        self.t_fw = float(t_fw)
        self.names = tuple(names)
        _check_hyper(self.Z, self.h, self.t_bw, self.t_fw)
        Z, Q = self.Z, self.Q
        if self.centres.ndim != 1 or self.mean_w.shape != (Z, Q):
            raise LearningError(f"ProMP: mean_w {self.mean_w.shape}, centres {self.centres.shape} and "
                                f"{Q} names are inconsistent")
        if len(set(self.names)) != Q:
            raise LearningError(f"ProMP: signal names {self.names} are not unique")
        self.weights = None if weights is None else _check_weights(weights, "ProMP")
        if self.weights is not None and self.weights.shape[1:] != (Z, Q):
            raise LearningError(f"ProMP: weights have shape {self.weights.shape}, expected (D, {Z}, {Q})")
        if cov_w is None:
            if self.weights is None:
                raise LearningError("ProMP: give cov_w or the per-demonstration weights")
            self._cov_w = None
            self.cov_from_weights = True
        else:
            self._cov_w = np.asarray(cov_w, dtype=float)
            if self._cov_w.shape != (Z * Q, Z * Q):
                raise LearningError(f"ProMP: cov_w has shape {self._cov_w.shape}, expected {(Z * Q, Z * Q)}")
            self.cov_from_weights = False
        self._factor: np.ndarray | None = None

    def __repr__(self) -> str:
        return (f"ProMP(Z={self.Z}, Q={self.Q}, D={self.D}, h={self.h:g}, domain=[{self.t_bw:g}, "
                f"{self.t_fw:g}], names={self.names})")

    @property
    def cov_w(self) -> np.ndarray:
        """Sigma_w (2-11), (Z Q, Z Q)."""
        if self._cov_w is None:
            _, self._cov_w = weight_distribution(self.weights, warn=False)
        return self._cov_w

    # -- construction ------------------------------------------------------

    @classmethod
    def fit(cls, ts: Sequence[np.ndarray], xis: Sequence[np.ndarray], *, Z: int, h: float,
            t_bw: float, t_fw: float, names: Sequence[str], lambda_reg: float = 0.0,
            what: str = "ProMP") -> ProMP:
        """Fit one weight vector per demonstration (2-8) and their Gaussian (2-10, 2-11).

        Args:
            ts: per demonstration, the sample times, shape (L_d,), inside [t_bw, t_fw].
            xis: per demonstration, the samples, shape (L_d, Q).

        Warns:
            LearningWarning: ill-conditioned fits; D = 1 (zero covariance).
        """
        _check_hyper(Z, h, t_bw, t_fw)
        if len(ts) == 0 or len(ts) != len(xis):
            raise LearningError(f"{what}: need one time array per data array and at least one "
                                f"demonstration (got {len(ts)} and {len(xis)})")
        centres = rbf_centres(int(Z), t_bw, t_fw)
        Ws = []
        for d, (t, xi) in enumerate(zip(ts, xis, strict=True)):
            t = np.asarray(t, dtype=float)
            lo, hi = _domain_tol(t_bw, t_fw)
            if t.size and (t.min() < lo or t.max() > hi):
                raise LearningError(f"{what}: demonstration {d} has samples over [{t.min():.6g}, "
                                    f"{t.max():.6g}] s, outside the domain [{t_bw}, {t_fw}] s")
            W = fit_weights(t, xi, centres, h, lambda_reg, what=f"{what}, demonstration {d}")
            if W.shape[1] != len(names):
                raise LearningError(f"{what}: demonstration {d} has {W.shape[1]} signals, "
                                    f"{len(names)} names given")
            Ws.append(W)
        weights = np.stack(Ws)
        if weights.shape[0] == 1:
            warnings.warn(f"{what}: only one demonstration (D = 1); the weight covariance is zero",
                          LearningWarning, stacklevel=2)
        return cls(weights.mean(axis=0), None, centres, h, t_bw, t_fw, tuple(names), weights)

    def with_mean(self, mean_w: np.ndarray) -> ProMP:
        """The same basis with another weight mean and zero covariance (e.g. a sample).

        The result holds ``mean_w`` as its single "demonstration" (D = 1).
        """
        m = np.array(mean_w, dtype=float).reshape(self.Z, self.Q)
        return ProMP(m, None, self.centres.copy(), self.h, self.t_bw, self.t_fw, self.names, m[None].copy())

    def condition(self, t, y, names: Sequence[str] | None = None, sigma_y: float = 1e-4, *,
                  yd=None, sigma_yd: float | None = None, prior_cov: np.ndarray | None = None) -> ProMP:
        """Gaussian conditioning of the weight distribution on via points (Paraschos et al., beyond the thesis).

        The thesis fits ``w ~ N(mu_w, Sigma_w)`` (2-10, 2-11) and evaluates
        ``mu_xi(t) = psi(t) mu_w`` (2-13), ``Sigma_xi(t) = psi(t) Sigma_w psi(t)^T`` (2-14)
        and ``d mu_xi / dt = dpsi(t) mu_w`` (2-15, 2-16); it never conditions. Observing
        ``y* = Psi^T w + eps``, ``eps ~ N(0, Sigma_y*)``, where the columns of ``Psi`` are
        the rows of ``psi(t_k)`` (2-6) (or of ``dpsi(t_k)`` for a velocity) picked out by
        the conditioned signals, Bayes' rule for jointly Gaussian variables gives::

            mu_w'    = mu_w + Sigma_w Psi (Sigma_y* + Psi^T Sigma_w Psi)^-1 (y* - Psi^T mu_w)
            Sigma_w' = Sigma_w - Sigma_w Psi (Sigma_y* + Psi^T Sigma_w Psi)^-1 Psi^T Sigma_w

        and the conditioned trajectory distribution follows from (2-13, 2-14) with
        ``mu_w', Sigma_w'``. Solved with :func:`numpy.linalg.solve` (no explicit inverse).

        Args:
            t: via-point time(s) [s], scalar or (n,), inside the domain.
            y: desired values, (len(names),) for scalar t or (n, len(names)); NaN entries
                are not conditioned.
            names: the conditioned signals (default: all, in order).
            sigma_y: standard deviation of the via-point noise Sigma_y* = sigma_y^2 I
                [unit of the signal] (> 0).
            yd: optional desired time derivatives, same shape as ``y`` (NaN: free),
                conditioned through ``dpsi`` (2-16).
            sigma_yd: their noise std [unit/s] (default ``sigma_y``).
            prior_cov: optional (Z Q, Z Q) covariance added to Sigma_w before
                conditioning. Sigma_w (2-11) has rank <= D - 1: with five
                demonstrations it can only move the mean inside the demonstrated
                spread; a prior such as :meth:`smooth_prior` lets a via point far
                outside it be reached with a smooth deformation.

        Returns:
            A new ProMP (same basis) with ``mean_w = mu_w'`` and ``cov_w = Sigma_w'``
            (explicit, no per-demonstration weights).
        """
        names = self.names if names is None else tuple(names)
        cols = [self.index(n) for n in names]
        ta = np.atleast_1d(self.check_domain(t))
        rows, targets, noise = [], [], []
        sy = float(sigma_y)
        syd = sy if sigma_yd is None else float(sigma_yd)
        if not (math.isfinite(sy) and sy > 0 and math.isfinite(syd) and syd > 0):
            raise LearningError(f"conditioning: sigma_y = {sigma_y!r}, sigma_yd = {sigma_yd!r} must be finite and > 0")
        phi, dphi = rbf_basis(ta, self.centres, self.h, derivative=True)
        for vals, B, s in ((y, phi, sy), (yd, dphi, syd)):
            if vals is None:
                continue
            v = np.asarray(vals, dtype=float).reshape(ta.size, len(cols))
            for k in range(ta.size):
                for j, q in enumerate(cols):
                    if math.isfinite(v[k, j]):
                        row = np.zeros((self.Z, self.Q))
                        row[:, q] = B[k]
                        rows.append(row.reshape(-1))
                        targets.append(v[k, j])
                        noise.append(s * s)
        if not rows:
            raise LearningError("conditioning: no finite via-point value given")
        Psi = np.array(rows).T                                  # (Z Q, m)
        S = self.cov_w if prior_cov is None else self.cov_w + np.asarray(prior_cov, dtype=float)
        mu = self.mean_w.reshape(-1)
        SPsi = S @ Psi                                          # Sigma_w Psi
        G = Psi.T @ SPsi + np.diag(noise)                       # Sigma_y* + Psi^T Sigma_w Psi
        G = 0.5 * (G + G.T)
        K = np.linalg.solve(G, SPsi.T).T                        # Sigma_w Psi G^-1
        mu_c = mu + K @ (np.array(targets) - Psi.T @ mu)
        S_c = S - K @ SPsi.T
        S_c = 0.5 * (S_c + S_c.T)
        return ProMP(mu_c.reshape(self.Z, self.Q), S_c, self.centres.copy(), self.h, self.t_bw, self.t_fw,
                     self.names)

    def smooth_prior(self, std, length: float, names: Sequence[str] | None = None) -> np.ndarray:
        """A (Z Q, Z Q) prior covariance for :meth:`condition`: per signal, independent
        weights correlated over the centres, ``std^2 exp(-(c_u - c_v)^2 / (2 length^2))``.

        ``std`` [unit]: a scalar or one per name; ``length`` [s] the time scale of the
        deformation that conditioning may add; signals not named get no prior.
        """
        names = self.names if names is None else tuple(names)
        stds = np.broadcast_to(np.asarray(std, dtype=float), (len(names),))
        d = self.centres[:, None] - self.centres[None, :]
        C = np.exp(-(d * d) / (2.0 * float(length) ** 2))
        P = np.zeros((self.Z, self.Q, self.Z, self.Q))
        for n, s in zip(names, stds, strict=True):
            q = self.index(n)
            P[:, q, :, q] = s * s * C
        return P.reshape(self.Z * self.Q, self.Z * self.Q)

    # -- shape ---------------------------------------------------------------

    @property
    def Z(self) -> int:
        return int(self.centres.shape[0])

    @property
    def Q(self) -> int:
        return len(self.names)

    @property
    def D(self) -> int:
        return 0 if self.weights is None else int(self.weights.shape[0])

    @property
    def domain(self) -> tuple[float, float]:
        return (self.t_bw, self.t_fw)

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise LearningError(f"no signal {name!r}; this ProMP has {', '.join(self.names)}") from None

    # -- evaluation ----------------------------------------------------------

    def check_domain(self, t) -> np.ndarray:
        """``t`` as a float array; DomainError if any value is outside [t_bw, t_fw] or NaN."""
        ta = np.asarray(t, dtype=float)
        lo, hi = _domain_tol(self.t_bw, self.t_fw)
        bad = ~((ta >= lo) & (ta <= hi))
        if np.any(bad):
            first = float(np.atleast_1d(ta[bad] if ta.ndim else ta)[0])
            raise DomainError(f"t = {first!r} s is outside this ProMP's domain [{self.t_bw}, {self.t_fw}] s "
                              f"(signals {', '.join(self.names)}); the reference is not extrapolated: "
                              "extend the data further (ProMPParams.t_bw / t_fw)")
        return ta

    def basis(self, t, *, derivative: bool = False):
        """``Phi(t)`` (n_t, Z) and, with ``derivative``, ``dPhi(t)``; domain checked."""
        ta = self.check_domain(t)
        return rbf_basis(ta, self.centres, self.h, derivative=derivative)

    @staticmethod
    def _out(t, arr):
        return arr[0] if np.ndim(t) == 0 else arr

    def mean(self, t) -> np.ndarray:
        """mu_xi(t) (2-13): (Q,) for scalar t, (n_t, Q) otherwise."""
        return self._out(t, self.basis(t) @ self.mean_w)

    def velocity(self, t) -> np.ndarray:
        """d mu_xi / dt (2-15) [unit/s]: (Q,) or (n_t, Q)."""
        _, dphi = self.basis(t, derivative=True)
        return self._out(t, dphi @ self.mean_w)

    def acceleration(self, t) -> np.ndarray:
        """d^2 mu_xi / dt^2 [unit/s^2]: (Q,) or (n_t, Q) (the second derivative of the basis, :func:`rbf_basis`)."""
        ta = self.check_domain(t)
        _, _, ddphi = rbf_basis(ta, self.centres, self.h, second=True)
        return self._out(t, ddphi @ self.mean_w)

    def _projected_factor(self, B: np.ndarray) -> np.ndarray:
        """psi(t) F for each t: (n_t, Q, r), with F F^T = Sigma_w."""
        F = self._weight_factor().reshape(self.Z, self.Q, -1)
        return np.einsum("tz,zqr->tqr", B, F, optimize=True)

    def _cov_from(self, B: np.ndarray) -> np.ndarray:
        if self.cov_from_weights:
            G = self._projected_factor(B)
            out = np.einsum("tqr,tsr->tqs", G, G, optimize=True)
        else:
            S = self.cov_w.reshape(self.Z, self.Q, self.Z, self.Q)
            out = np.stack([np.einsum("z,zqyr,y->qr", b, S, b, optimize=True) for b in B])
        return 0.5 * (out + out.transpose(0, 2, 1))

    def _var_from(self, B: np.ndarray) -> np.ndarray:
        if self.cov_from_weights:
            G = self._projected_factor(B)
            return np.einsum("tqr,tqr->tq", G, G)
        S = self.cov_w.reshape(self.Z, self.Q, self.Z, self.Q)
        var = np.empty((B.shape[0], self.Q))
        for q in range(self.Q):
            var[:, q] = np.einsum("tz,zy,ty->t", B, S[:, q, :, q], B, optimize=True)
        return np.maximum(var, 0.0)

    def cov(self, t) -> np.ndarray:
        """Sigma_xi(t) = psi Sigma_w psi^T (2-14): (Q, Q) or (n_t, Q, Q)."""
        return self._out(t, self._cov_from(self.basis(t)))

    def var(self, t) -> np.ndarray:
        """Diagonal of Sigma_xi(t): (Q,) or (n_t, Q)."""
        return self._out(t, self._var_from(self.basis(t)))

    def std(self, t) -> np.ndarray:
        """Standard deviation of each signal: (Q,) or (n_t, Q)."""
        return np.sqrt(self.var(t))

    def velocity_std(self, t) -> np.ndarray:
        """Standard deviation of each signal's time derivative, from dPsi Sigma_w dPsi^T: (Q,) or (n_t, Q)."""
        _, dphi = self.basis(t, derivative=True)
        return self._out(t, np.sqrt(self._var_from(dphi)))

    # -- sampling ------------------------------------------------------------

    def _weight_factor(self) -> np.ndarray:
        """A (Z Q, r) matrix F with F F^T = Sigma_w.

        When Sigma_w is (2-11) of the stored weights, F = (w^d - mu_w)^T / sqrt(D)
        (rank <= D - 1, exact); otherwise from an eigendecomposition.
        """
        if self._factor is None:
            if self.cov_from_weights:
                dev = (self.weights - self.weights.mean(axis=0)).reshape(self.D, -1)
                F = dev.T / math.sqrt(self.D)
            else:
                lam, V = np.linalg.eigh(self.cov_w)
                keep = lam > lam.max(initial=0.0) * 1e-12
                F = V[:, keep] * np.sqrt(lam[keep])
            self._factor = F
        return self._factor

    def sample_weights(self, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """n weight draws from N(mu_w, Sigma_w), shape (n, Z, Q)."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator (np.random.default_rng(seed))")
        F = self._weight_factor()
        z = rng.standard_normal((n, F.shape[1]))
        return (self.mean_w.reshape(-1)[None, :] + z @ F.T).reshape(n, self.Z, self.Q)

    def sample(self, t, rng: np.random.Generator, n: int = 1) -> np.ndarray:
        """n trajectories drawn from the distribution, evaluated at t.

        Returns:
            (n, Q) for scalar t, (n, n_t, Q) otherwise.
        """
        B = self.basis(t)
        Ws = self.sample_weights(rng, n)
        out = np.einsum("tz,nzq->ntq", B, Ws)
        return out[:, 0, :] if np.ndim(t) == 0 else out

    def evaluator(self) -> ScalarEvaluator:
        """A fast, allocation-light evaluator of (mean, velocity) at scalar t."""
        return ScalarEvaluator(self)

    # -- (de)serialization ---------------------------------------------------

    def to_arrays(self, prefix: str) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays and a JSON-able header describing this ProMP (exact round trip).

        ``cov_w`` is stored only if it was given explicitly; otherwise it is
        (2-11) of the stored weights and recomputed, bit for bit, on load.
        """
        arrays = {prefix + "mean_w": self.mean_w, prefix + "centres": self.centres}
        if self.weights is not None:
            arrays[prefix + "weights"] = self.weights
        if not self.cov_from_weights:
            arrays[prefix + "cov_w"] = self.cov_w
        info = {"h": self.h, "t_bw": self.t_bw, "t_fw": self.t_fw, "names": list(self.names),
                "has_weights": self.weights is not None, "cov_from_weights": self.cov_from_weights}
        return arrays, info

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], info: dict, prefix: str) -> ProMP:
        weights = arrays[prefix + "weights"] if info.get("has_weights") else None
        cov_w = None if info.get("cov_from_weights") else arrays[prefix + "cov_w"]
        return cls(arrays[prefix + "mean_w"], cov_w, arrays[prefix + "centres"], float(info["h"]),
                   float(info["t_bw"]), float(info["t_fw"]), tuple(info["names"]), weights)


def _domain_tol(t_bw: float, t_fw: float) -> tuple[float, float]:
    tol = _DOMAIN_RTOL * max(1.0, abs(t_bw), abs(t_fw))
    return t_bw - tol, t_fw + tol


#: results of :meth:`ScalarEvaluator.evaluate` per ProMP, {t: (mean, velocity)}: a ProMP's mean weights never
#: change after construction, so the mean and velocity at a time are a pure function of it, and every
#: execution of a model (a sweep runs hundreds on one worker) asks for the same control instants
_MEMO: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: entries kept per ProMP (about 0.3 kB each); beyond it new times are computed and not stored (0: no memo)
MEMO_MAX = 50_000
#: times an evaluator with a clock evaluates at once on a memo miss (the sample and the next ones the clock
#: announces), in one batch of array operations that gives each time the bytes of a lone evaluation
PREFETCH = 32


def clear_memo() -> None:
    """Forget every ProMP's memo of evaluated times (the benchmark times cold executions with it), also for
    the evaluators that exist already (each holds its ProMP's memo)."""
    for memo in list(_MEMO.values()):
        memo.clear()                                # in place: every evaluator of a ProMP holds its memo


class ScalarEvaluator:
    """Mean and velocity of a :class:`ProMP` at one scalar t, with reused buffers.

    ``evaluate(t)`` returns ``(mean, velocity)``, two (Q,) arrays that are
    overwritten by the next call (copy them to keep them). Every evaluator of
    one ProMP shares a memo of the times it has evaluated (:data:`_MEMO`): a
    time seen before is copied from it, the same bytes the computation gives.

    ``clock`` (:meth:`set_clock`): None, or a callable ``clock(t, n)`` that returns the n sample
    times from t on (t first) at which the caller will ask next, exactly as
    its clock will read them (a plant's ``sample_times``; the rollout sets it).
    A memo miss then evaluates t and the next :data:`PREFETCH` - 1 of those
    times in one batch and memoizes them: the same bytes, in about half the
    time per sample. A miss at a time the clock's last batch spanned but did
    not name means the clock is wrong, and it is dropped.
    """

    def __init__(self, promp: ProMP):
        self.promp = promp
        self._memo = _MEMO.setdefault(promp, {})
        self._c = promp.centres.copy()
        # the centres as floats where they ascend (rbf_centres' always do): the smallest (t - c)^2 is then at
        # one of the two centres around t, and _compute finds it on floats instead of an array reduction
        cl = self._c.tolist()
        self._cl = cl if all(a <= b for a, b in zip(cl[:-1], cl[1:], strict=True)) else None
        self._W = np.ascontiguousarray(promp.mean_w)
        self._inv2h = 1.0 / (2.0 * promp.h)
        self._invh = 1.0 / promp.h
        self._lo, self._hi = _domain_tol(promp.t_bw, promp.t_fw)
        Z, Q = promp.Z, promp.Q
        self._d = np.empty(Z)
        self._e = np.empty(Z)
        self.mean = np.empty(Q)
        self.vel = np.empty(Q)
        self.set_clock(None)

    def set_clock(self, clock) -> None:
        """Evaluate ahead on ``clock`` (see the class docstring), or not (None)."""
        self.clock = clock
        self._span = (math.inf, -math.inf)          # (first, last) time of the clock's last batch

    def evaluate(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        hit = self._memo.get(t) if MEMO_MAX else None
        if hit is not None:                         # evaluated before (so inside the domain)
            self.mean[:] = hit[0]
            self.vel[:] = hit[1]
            return self.mean, self.vel
        if not (self._lo <= t <= self._hi):
            self.promp.check_domain(t)              # raises with the full message
        if self.clock is not None and len(self._memo) < MEMO_MAX:
            hit = self._ahead(t)
            if hit is not None:
                self.mean[:] = hit[0]
                self.vel[:] = hit[1]
                return self.mean, self.vel
        self._compute(t)
        if len(self._memo) < MEMO_MAX:
            m, v = self.mean.copy(), self.vel.copy()
            m.setflags(write=False)
            v.setflags(write=False)
            self._memo[t] = (m, v)
        return self.mean, self.vel

    def evaluate_shared(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """As :meth:`evaluate`, but the two arrays are read-only and never overwritten (the memo's own where
        the memo holds t): no copy on a memo hit."""
        hit = self._memo.get(t) if MEMO_MAX else None
        if hit is not None:
            return hit
        mean, vel = self.evaluate(t)
        hit = self._memo.get(t) if MEMO_MAX else None
        if hit is None:                             # the memo is full: copies of the buffers
            hit = (mean.copy(), vel.copy())
            hit[0].setflags(write=False)
            hit[1].setflags(write=False)
        return hit

    def _ahead(self, t: float):
        """Evaluate and memoize t and the clock's next times in one batch; the memo's entry of t, or None."""
        first, last = self._span
        if first < t <= last:                       # inside the last batch's span, yet not in it: a wrong clock
            self.clock = None
            return None
        lo, hi, memo = self._lo, self._hi, self._memo
        ahead = self.clock(t, PREFETCH)
        times = [] if ahead is None else [s for s in ahead if lo <= s <= hi and s not in memo]
        if not times or times[0] != t:
            self.clock = None
            return None
        times = times[:MEMO_MAX - len(memo)]
        self._span = (t, times[-1])
        means, vels = self._compute_rows(np.array(times))
        means.setflags(write=False)
        vels.setflags(write=False)
        for k, s in enumerate(times):
            memo[s] = (means[k], vels[k])
        return memo.get(t)

    def _compute_rows(self, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_compute` at each time of T (n,), rows (n, Q) of the means and the velocities, each row
        the bytes :meth:`_compute` gives: the element-wise operations and the row reductions round as on
        one row, and each product stays one vector-matrix ``np.dot`` (a matrix product rounds otherwise)."""
        W, dot = self._W, np.dot
        D = T[:, None] - self._c[None, :]          # t - c
        E = D * D
        E -= E.min(axis=1, keepdims=True)           # shift by the largest exponent
        E *= -self._inv2h
        np.exp(E, out=E)
        E *= (1.0 / E.sum(axis=1))[:, None]         # phi
        n = len(T)
        means, vels, g = np.empty((n, W.shape[1])), np.empty((n, W.shape[1])), np.empty(n)
        for k in range(n):
            dot(E[k], W, out=means[k])
            g[k] = dot(E[k], D[k])                  # sum_z phi_z (t - c_z)
        np.subtract(g[:, None], D, out=D)
        D *= E
        D *= self._invh                             # dphi
        for k in range(n):
            dot(D[k], W, out=vels[k])
        return means, vels

    def _min_sq(self, t: float, e: np.ndarray) -> float:
        """``e.min()`` of ``e = (t - c)^2``, the same float: (t - c) and its square round monotonically, so
        over ascending centres the smallest square is at the last centre <= t or the first >= t."""
        cl = self._cl
        if cl is None:
            return float(e.min())
        k = bisect_left(cl, t)
        if k == 0:
            d = t - cl[0]
            return d * d
        a = t - cl[k - 1]
        if k == len(cl):
            return a * a
        b = t - cl[k]
        return min(a * a, b * b)

    def _compute(self, t: float) -> None:
        d, e = self._d, self._e
        np.subtract(t, self._c, out=d)              # t - c
        np.multiply(d, d, out=e)
        np.subtract(e, self._min_sq(t, e), out=e)   # shift by the largest exponent
        np.multiply(e, -self._inv2h, out=e)
        np.exp(e, out=e)
        e *= 1.0 / e.sum()                          # phi
        np.dot(e, self._W, out=self.mean)
        g = float(np.dot(e, d))                     # sum_z phi_z (t - c_z)
        np.subtract(g, d, out=d)
        d *= e
        d *= self._invh                             # dphi
        np.dot(d, self._W, out=self.vel)
