"""
The learned torque-demand model of the anticipating law.

Each joint's applied torque is regressed on the measured accelerations of
all joints and a Fourier series in time with the reference period ``P``::

    u_i(t) = sum_j M_ij a_j(t) + c_i0 + sum_{k=1..N_i} (c_ik cos(k w t) + s_ik sin(k w t))

with ``w = 2 pi / P``.  The acceleration terms carry the effective inertia
(identified from whatever excitation the data holds: the start-up
transient, saturation episodes, changes of plan); the Fourier series carries
everything else that repeats with the reference: gravity, Coriolis and
friction along the path, and disturbances whose periods divide ``P``.  The
*demand* is then the torque that following the reference would need::

    D_i(t) = sum_j M_ij yd_ddot_j(t) + c_i0 + sum_k (...)

Nothing here knows the robot: the regressors are measured signals and the
reference, and every coefficient is fitted from logged data.

The number of harmonics ``N_i`` is chosen per joint by forward validation:
fit on the data older than ``lead`` seconds, predict the last ``lead``
seconds, keep the ``N`` with the smallest RMS error.  That error (N m) is the
model's credibility: extrapolating a Fourier series beyond the data it saw
(in the first reference period) or fitting a lumped term that does not repeat
with ``P`` both show up as a large validation error.

All functions are pure; the data are cell averages (see :mod:`.planner`).
"""

from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ['DemandModel', 'fourier_basis', 'fit_demand', 'predict_demand', 'n_columns']


def n_columns(n_joints: int, harmonics: int) -> int:
    """Return the number of regression coefficients for ``harmonics`` harmonics."""
    return n_joints + 1 + 2 * harmonics


def fourier_basis(t: np.ndarray, period: float, harmonics: int) -> np.ndarray:
    """
    Return ``[1, cos(w t), sin(w t), ..., cos(N w t), sin(N w t)]``, shape ``(K, 2N + 1)``.

    ``w = 2 pi / period``; ``t`` of shape ``(K,)``.
    """
    t = np.asarray(t, dtype=float)
    k = np.arange(1, harmonics + 1)
    phase = (2.0 * np.pi / period) * t[:, None] * k[None, :]
    out = np.empty((t.size, 1 + 2 * harmonics))
    out[:, 0] = 1.0
    out[:, 1::2] = np.cos(phase)
    out[:, 2::2] = np.sin(phase)
    return out


@dataclass(frozen=True)
class DemandModel:
    """
    Fitted demand model of one robot (all joints).

    Attributes
    ----------
    coef:
        ``(n, n + 1 + 2 N_max)``: row ``i`` is ``[M_i1 .. M_in, c_i0, c_i1, s_i1, ...]``
        padded with zeros beyond joint ``i``'s harmonics.
    harmonics:
        ``(n,)`` number of harmonics per joint (``-1``: no model).
    validation_rms:
        ``(n,)`` forward-validation RMS error, N m (``inf``: not enough data).
    period:
        Reference period ``P`` the Fourier series uses, s.
    t_end:
        Time of the newest data the model saw, s.
    t_start:
        Time of the oldest data the model saw, s.

    """

    coef: np.ndarray
    harmonics: np.ndarray
    validation_rms: np.ndarray
    period: float
    t_end: float
    t_start: float

    @property
    def inertia(self) -> np.ndarray:
        """Effective inertia ``M_hat`` (``(n, n)``, kg m^2) identified by the regression."""
        n = self.coef.shape[0]
        return self.coef[:, :n]


def _normal_equations(X: np.ndarray, Y: np.ndarray):
    return X.T @ X, X.T @ Y


def _solve_block(G: np.ndarray, h: np.ndarray, size: int, ridge: np.ndarray,
                 prior: np.ndarray, n: int) -> np.ndarray:
    """
    Solve the leading ``size`` block of the ridge-regularised normal equations.

    ``ridge`` (``(size,)``) adds ``ridge_c (theta_c - prior_c)^2`` per
    coefficient; ``prior`` is ``(size, J)`` (one column per right-hand side).
    Columns are equilibrated (scaled to unit diagonal) before the solve.
    """
    A = G[:size, :size] + np.diag(ridge)
    b = h[:size] + ridge[:, None] * prior
    d = np.sqrt(np.maximum(np.diag(A), np.finfo(float).tiny))
    As = A / d[:, None] / d[None, :]
    As[np.diag_indices(size)] += 1e-12
    return np.linalg.solve(As, b / d[:, None]) / d[:, None]


def fit_demand(t: np.ndarray, u: np.ndarray, acc: np.ndarray, period: float, *,
               max_harmonics: int, lead: float, inertia_prior: np.ndarray,
               inertia_weight: float, min_rows_per_coef: float = 3.0) -> DemandModel:
    """
    Fit the demand model of one robot to logged cell averages.

    Parameters
    ----------
    t:
        ``(C,)`` cell times, s, increasing.
    u:
        ``(C, n)`` mean applied torque, N m.
    acc:
        ``(C, n)`` mean measured acceleration, rad/s^2 (the same cells).
    period:
        Reference period, s.
    max_harmonics:
        Largest ``N`` tried.
    lead:
        Forward-validation window, s (the last ``lead`` seconds of data).
    inertia_prior:
        ``(n, n)`` value the inertia coefficients are pulled towards (the
        previous estimate), kg m^2.
    inertia_weight:
        Weight of that pull per data row, (N m)^2 / (kg m^2)^2; small, so that
        it only decides directions the data do not excite.
    min_rows_per_coef:
        A candidate ``N`` needs this many training rows per coefficient.

    Returns
    -------
    DemandModel
        ``harmonics`` is ``-1`` and ``validation_rms`` ``inf`` for a joint
        with too little data.

    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    acc = np.asarray(acc, dtype=float)
    n = u.shape[1]
    width = n_columns(n, max_harmonics)
    coef = np.zeros((n, width))
    harmonics = np.full(n, -1, dtype=int)
    rms = np.full(n, np.inf)
    empty = DemandModel(coef, harmonics, rms, float(period),
                        float(t[-1]) if t.size else -np.inf, float(t[0]) if t.size else -np.inf)
    if t.size == 0:
        return empty
    X = np.hstack([acc, fourier_basis(t, period, max_harmonics)])
    train = t <= t[-1] - lead
    valid = ~train
    n_train = int(train.sum())
    if n_train == 0 or not valid.any():
        return empty
    ridge = np.zeros(width)
    ridge[:n] = inertia_weight
    prior = np.zeros((width, n))
    prior[:n, :] = np.asarray(inertia_prior, dtype=float).T       # column i: joint i's row
    G_tr, h_tr = _normal_equations(X[train], u[train])
    G_all, h_all = _normal_equations(X, u)
    best = np.full(n, np.inf)
    best_n = np.full(n, -1, dtype=int)
    for N in range(0, max_harmonics + 1):
        size = n_columns(n, N)
        if n_train < min_rows_per_coef * size:
            break
        theta = _solve_block(G_tr, h_tr, size, n_train * ridge[:size], prior[:size], n)
        resid = X[valid, :size] @ theta - u[valid]
        score = np.sqrt(np.mean(resid * resid, axis=0))
        better = score < best
        best = np.where(better, score, best)
        best_n = np.where(better, N, best_n)
    for i in range(n):
        if best_n[i] < 0:
            continue
        size = n_columns(n, int(best_n[i]))
        theta = _solve_block(G_all, h_all[:, i:i + 1], size, t.size * ridge[:size],
                             prior[:size, i:i + 1], n)[:, 0]
        coef[i, :size] = theta
        harmonics[i] = best_n[i]
        rms[i] = best[i]
    return DemandModel(coef, harmonics, rms, float(period), float(t[-1]), float(t[0]))


def predict_demand(model: DemandModel, t: np.ndarray, yd_ddot: np.ndarray,
                   joints: Sequence[int] = ()) -> np.ndarray:
    """
    Return the predicted demand ``D(t)`` along the reference, ``(K, n)``, N m.

    ``yd_ddot`` is the reference acceleration at ``t`` (``(K, n)``).  Joints
    without a model (``harmonics < 0``) are NaN.  ``joints`` restricts the
    evaluation (others NaN); empty means all.
    """
    t = np.asarray(t, dtype=float)
    n = model.coef.shape[0]
    out = np.full((t.size, n), np.nan)
    n_max = int(np.max(model.harmonics, initial=-1))
    if n_max < 0:
        return out
    basis = fourier_basis(t, model.period, n_max)
    for i in (joints or range(n)):
        N = int(model.harmonics[i])
        if N < 0:
            continue
        c = model.coef[i]
        out[:, i] = yd_ddot @ c[:n] + basis[:, :1 + 2 * N] @ c[n:n + 1 + 2 * N]
    return out
