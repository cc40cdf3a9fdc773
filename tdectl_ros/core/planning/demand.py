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
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .disturbance import estimate_frequencies, sinusoid_basis
from .features import feature_blocks, inertia_rows, inertia_trig, state_features

__all__ = ['DemandModel', 'fourier_basis', 'fit_demand', 'predict_demand', 'n_columns',
           'BASES', 'base_features', 'base_inertia', 'time_features', 'StateDemand', 'design',
           'fit_state_demand', 'state_rows', 'predict_state', 'leverage', 'state_inertia',
           'state_inertias', 'state_inertia_matrix']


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


def _normal_equations(X: np.ndarray, Y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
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
    theta: np.ndarray = np.linalg.solve(As, b / d[:, None]) / d[:, None]
    return theta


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


# --------------------------------------------------------------------------- state and time

#: Feature sets of :class:`StateDemand`: the state features of :mod:`.features`, or
#: the accelerations and a constant only (the state model off).
BASES = ('state', 'acc')


def base_features(base: str, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Return the state part of the design, ``(K, F)`` (see :data:`BASES`)."""
    if base == 'state':
        return state_features(q, qd, qdd)
    qdd = np.atleast_2d(np.asarray(qdd, dtype=float))
    return np.hstack([qdd, np.ones((qdd.shape[0], 1))])


def base_inertia(base: str, q: np.ndarray, joint: int) -> np.ndarray:
    """Return ``d (base features) / d qdd_joint``, ``(K, F)``."""
    if base == 'state':
        return inertia_rows(q, joint)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    out = np.zeros((q.shape[0], q.shape[1] + 1))
    out[:, joint] = 1.0
    return out


def time_features(t: np.ndarray, period: Optional[float], harmonics: int,
                  frequencies: Sequence[float]) -> np.ndarray:
    """Return ``[Fourier(P, N) without its constant, sinusoids(frequencies)]``, ``(K, .)``."""
    t = np.asarray(t, dtype=float)
    parts = []
    if harmonics > 0 and period is not None:
        parts.append(fourier_basis(t, period, harmonics)[:, 1:])
    if len(frequencies):
        parts.append(sinusoid_basis(t, frequencies))
    return np.hstack(parts) if parts else np.zeros((t.size, 0))


@dataclass(frozen=True)
class StateDemand:
    """
    Fitted state-and-time demand model of one robot (all joints).

    The design has the columns ``[base features, Fourier(P, harmonics),
    sinusoids(frequencies)]`` (:func:`design`), equilibrated by ``scale``;
    joint ``i`` uses the columns ``columns[i]`` (its candidate, chosen by
    forward validation) with coefficients ``coef[i]`` (on the scaled columns).

    Attributes
    ----------
    base:
        ``'state'`` or ``'acc'`` (:data:`BASES`).
    period, harmonics, frequencies:
        The time part of the design: reference period (``None``: none), its
        harmonics, the identified disturbance frequencies (rad/s).
    scale:
        ``(p,)`` column scales (RMS over the training data).
    columns:
        Per joint, the indices of the columns used (empty: no model).
    coef:
        Per joint, the coefficients of those columns.
    leverage_columns:
        Per joint, those of its columns that do not depend on the
        acceleration (the torque is linear in it): their leverage tells
        how far a position, velocity and phase are from the data.
    gram_inv:
        Per joint, the inverse of the regularised normal matrix of the
        leverage columns (scaled).
    leverage_max:
        ``(n,)`` largest leverage of the data rows (every second row).
    validation_rms:
        ``(n,)`` forward-validation RMS error, N m (``inf``: no model).
    residual_rms:
        ``(n,)`` RMS of the fit's residual on all data, N m.
    t_start, t_end:
        Times of the oldest and newest data, s.

    """

    base: str
    period: Optional[float]
    harmonics: int
    frequencies: Tuple[float, ...]
    scale: np.ndarray
    columns: Tuple[np.ndarray, ...]
    coef: Tuple[np.ndarray, ...]
    leverage_columns: Tuple[np.ndarray, ...]
    gram_inv: Tuple[np.ndarray, ...]
    leverage_max: np.ndarray
    validation_rms: np.ndarray
    residual_rms: np.ndarray
    t_start: float
    t_end: float

    def uses_time(self, joint: int) -> bool:
        """Return True when joint ``joint``'s model has columns that depend on time."""
        return bool(np.any(self.columns[joint] >= self.scale.size - self.n_time))

    @property
    def n_time(self) -> int:
        """Return the number of time columns of the design."""
        return 2 * (self.harmonics if self.period is not None else 0) \
            + 2 * len(self.frequencies)

    def harmonics_used(self, joint: int) -> bool:
        """Return True when joint ``joint``'s model uses the harmonics of the period."""
        first = self.scale.size - self.n_time
        last = first + 2 * (self.harmonics if self.period is not None else 0)
        return bool(np.any((self.columns[joint] >= first) & (self.columns[joint] < last)))


#: Ridge weights tried, as multiples of the ``ridge`` setting (chosen by validation).
RIDGE_FACTORS = (1.0, 1e2, 1e4)


def design(model_base: str, t: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
           period: Optional[float], harmonics: int, frequencies: Sequence[float]) -> np.ndarray:
    """Return the unscaled design ``[base, Fourier(P, N), sinusoids]``, ``(K, p)``."""
    return np.hstack([base_features(model_base, q, qd, qdd),
                      time_features(t, period, harmonics, frequencies)])


def _ridge_solve(G: np.ndarray, b: np.ndarray, idx: np.ndarray, lam: float) -> np.ndarray:
    A = G[np.ix_(idx, idx)].copy()
    A[np.diag_indices(idx.size)] += lam
    return np.linalg.solve(A, b[idx])


def fit_state_demand(t: np.ndarray, q: np.ndarray, qd: np.ndarray, acc: np.ndarray,
                     u: np.ndarray, *, base: str, period: Optional[float], harmonics: int,
                     max_frequencies: int, max_frequency: float, lead: float, ridge: float,
                     frequencies: Optional[Sequence[float]] = None,
                     min_rows_per_coef: float = 2.0) -> Optional[StateDemand]:
    """
    Fit the state-and-time demand model of one robot to logged cell averages.

    Per joint, the candidates are the base features with the first ``k``
    identified frequencies (``k = 0 .. max_frequencies``) and, for a periodic
    reference, the base features with the ``harmonics`` of its period, alone
    and with those frequencies that are not harmonics; the one with the
    smallest forward-validation error (fit on the data older than ``lead``,
    predict the rest) is refitted on all data.  The frequencies are
    identified (:func:`~.disturbance.estimate_frequencies`) beside the base
    features, on the training data only.

    Parameters
    ----------
    t:
        ``(C,)`` cell times, s, increasing.
    q, qd, acc:
        ``(C, n)`` mean measured position, velocity and acceleration.
    u:
        ``(C, n)`` mean applied torque, N m.
    base:
        ``'state'`` or ``'acc'`` (:data:`BASES`).
    period:
        Reference period, s, or ``None``.
    harmonics:
        Harmonics of the period in the design (ignored without a period).
    max_frequencies, max_frequency:
        Largest number of disturbance frequencies, and the highest searched (rad/s).
    lead:
        Forward-validation window, s.
    ridge:
        Ridge weight per data row on the equilibrated columns.
    frequencies:
        Disturbance frequencies to use instead of identifying them (rad/s;
        at most ``max_frequencies`` are used).
    min_rows_per_coef:
        A candidate needs this many training rows per coefficient.

    Returns
    -------
    StateDemand or None
        ``None`` when there are too few data for the smallest candidate.

    """
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return None
    n = u.shape[1]
    N = harmonics if period is not None else 0
    train = t <= t[-1] - lead
    valid = ~train
    n_tr = int(train.sum())
    X0 = design(base, t, q, qd, acc, period, N, ())
    n_base = X0.shape[1] - 2 * N
    if n_tr < min_rows_per_coef * n_base or not valid.any():
        return None
    scale0 = np.sqrt(np.mean(X0[train] ** 2, axis=0))
    scale0[scale0 <= 0.0] = 1.0
    Z0 = X0 / scale0
    lam_tr = ridge * n_tr
    freqs: Tuple[float, ...] = ()
    resolution = math.inf
    if frequencies is not None:
        freqs = tuple(float(w) for w in frequencies)[:max_frequencies]
        span = float(t[train][-1] - t[train][0])
        resolution = 2.0 * math.pi / span if span > 0.0 else math.inf
    elif max_frequencies > 0:
        est = estimate_frequencies(t[train], u[train], max_frequencies,
                                   max_frequency=max_frequency, basis=Z0[train, :n_base])
        freqs, resolution = est.frequencies, est.resolution
    K = len(freqs)
    if K:
        S = sinusoid_basis(t, freqs)
        sscale = np.sqrt(np.mean(S[train] ** 2, axis=0))
        sscale[sscale <= 0.0] = 1.0
        Z = np.hstack([Z0, S / sscale])
        scale = np.concatenate([scale0, sscale])
    else:
        Z, scale = Z0, scale0
    G = Z[train].T @ Z[train]
    b = Z[train].T @ u[train]
    # candidates: the base with the first k frequencies (k = 0 .. K); with a period, the
    # base with its harmonics, alone and with the frequencies that are not harmonics;
    # each with the state features or only their acceleration and constant columns,
    # and with three ridge weights
    harm_cols = list(range(n_base, n_base + 2 * N))
    freq_cols = [list(range(n_base + 2 * N + 2 * k, n_base + 2 * N + 2 * k + 2))
                 for k in range(K)]
    times = [sum(freq_cols[:k], []) for k in range(K + 1)]
    if N and period is not None:
        other = [c for k, c in enumerate(freq_cols)
                 if min(abs(freqs[k] - 2.0 * math.pi * h / period) for h in range(1, N + 1))
                 >= resolution]
        times.append(harm_cols)
        if other:
            times.append(harm_cols + sum(other, []))
    bases = [list(range(n_base))]
    if base == 'state':
        bases.append(list(_acceleration_columns(n)))
    candidates = [np.array(bc + tc) for bc in bases for tc in times
                  if n_tr >= min_rows_per_coef * (len(bc) + len(tc))]
    best = np.full(n, np.inf)
    best_idx: List[Optional[np.ndarray]] = [None] * n
    best_lam = np.full(n, ridge)
    if candidates:
        # every candidate at every ridge weight, in one batched solve
        first = [c for c in candidates for _ in RIDGE_FACTORS]
        lams = np.tile(np.asarray(RIDGE_FACTORS) * lam_tr, len(candidates))
        scores = _batched_scores(G, b, Z[valid], u[valid], first, lams)     # (C, n)
        for i in range(n):
            c = int(np.argmin(scores[:, i]))
            if np.isfinite(scores[c, i]):
                best[i] = float(scores[c, i])
                best_idx[i] = first[c]
                best_lam[i] = ridge * RIDGE_FACTORS[c % len(RIDGE_FACTORS)]
    G_all = Z.T @ Z
    b_all = Z.T @ u
    inertia_cols = _inertia_columns(base, n, X0.shape[1])
    columns, coefs, bias_cols, invs = [], [], [], []
    hmax = np.zeros(n)
    resid_rms = np.full(n, np.inf)
    for i in range(n):
        idx = best_idx[i]
        if idx is None:
            columns.append(np.zeros(0, dtype=int))
            bias_cols.append(np.zeros(0, dtype=int))
            coefs.append(np.zeros(0))
            invs.append(np.zeros((0, 0)))
            continue
        lam = best_lam[i] * t.size
        theta = _ridge_solve(G_all, b_all[:, i:i + 1], idx, lam)[:, 0]
        r = Z[:, idx] @ theta - u[:, i]
        resid_rms[i] = float(np.sqrt(np.mean(r * r)))
        # leverage of the columns that do not depend on the acceleration: how new a
        # position, velocity (and phase) is; the torque is linear in the acceleration
        jdx = idx[~np.isin(idx, inertia_cols)]
        A = G_all[np.ix_(jdx, jdx)].copy()
        A[np.diag_indices(jdx.size)] += lam
        A_inv = np.linalg.inv(A)
        Zi = Z[::2, jdx]
        hmax[i] = float(np.max(np.sum((Zi @ A_inv) * Zi, axis=1)))
        columns.append(idx)
        bias_cols.append(jdx)
        coefs.append(theta)
        invs.append(A_inv)
    return StateDemand(base, period, N, freqs, scale, tuple(columns), tuple(coefs),
                       tuple(bias_cols), tuple(invs), hmax, best, resid_rms, float(t[0]),
                       float(t[-1]))


def _batched_scores(G: np.ndarray, b: np.ndarray, Zv: np.ndarray, uv: np.ndarray,
                    candidates: Sequence[np.ndarray], lams: np.ndarray) -> np.ndarray:
    """Return the validation RMS of each candidate's ridge fit, ``(C, n)`` (one batched solve)."""
    p = G.shape[0]
    masks = np.zeros((len(candidates), p))
    for c, idx in enumerate(candidates):
        masks[c, idx] = 1.0
    A = G[None, :, :] * (masks[:, :, None] * masks[:, None, :])
    diag = np.arange(p)
    A[:, diag, diag] += masks * lams[:, None] + (1.0 - masks)
    theta = np.linalg.solve(A, b[None, :, :] * masks[:, :, None])          # (C, p, n)
    err = np.matmul(Zv[None], theta) - uv[None]
    rms: np.ndarray = np.sqrt(np.mean(err * err, axis=1))
    return rms


def _acceleration_columns(n: int) -> np.ndarray:
    """Return the state-feature columns ``1`` and ``qdd_j 1``: the model without the state."""
    g, inert, _, _ = feature_blocks(n)
    m = inert // n
    return np.array([0] + [g + j * m for j in range(n)])


def _inertia_columns(base: str, n: int, width: int) -> np.ndarray:
    """Return the indices of the base columns that are proportional to an acceleration."""
    if base != 'state':
        return np.arange(n)
    g, inert, _, _ = feature_blocks(n)
    return np.arange(g, g + inert)


def state_rows(model: StateDemand, t: np.ndarray, q: np.ndarray, qd: np.ndarray,
               qdd: np.ndarray) -> np.ndarray:
    """Return the scaled design rows of ``model`` at the given times and states, ``(K, p)``."""
    rows: np.ndarray = design(model.base, t, q, qd, qdd, model.period, model.harmonics,
                              model.frequencies) / model.scale
    return rows


def predict_state(model: StateDemand, joint: int, rows: np.ndarray) -> np.ndarray:
    """Return joint ``joint``'s predicted torque at the scaled design ``rows``, ``(K,)``, N m."""
    idx = model.columns[joint]
    if idx.size == 0:
        return np.full(rows.shape[0], np.nan)
    out: np.ndarray = rows[:, idx] @ model.coef[joint]
    return out


def leverage(model: StateDemand, joint: int, rows: np.ndarray) -> np.ndarray:
    """
    Return the leverage ``z^T A^-1 z`` of each scaled row for joint ``joint``, ``(K,)``.

    ``z`` are the row's leverage columns (those that do not depend on the
    acceleration), ``A`` their regularised normal matrix over the data.
    """
    idx = model.leverage_columns[joint]
    if model.columns[joint].size == 0:
        return np.full(rows.shape[0], np.inf)
    Zi = rows[:, idx]
    out: np.ndarray = np.sum((Zi @ model.gram_inv[joint]) * Zi, axis=1)
    return out


def state_inertias(model: StateDemand, q: np.ndarray) -> np.ndarray:
    """Return the identified effective inertia ``M_jj(q)`` of every joint, ``(K, n)``, kg m^2."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[1]
    out = np.full(q.shape, np.nan)
    if model.base == 'state':
        T = inertia_trig(q)
        m = T.shape[1]
        g = feature_blocks(n)[0]
        for j in range(n):
            idx = model.columns[j]
            if idx.size == 0:
                continue
            coef = np.zeros(model.scale.size)
            coef[idx] = model.coef[j]
            coef = coef / model.scale
            out[:, j] = T @ coef[g + j * m:g + (j + 1) * m]
        return out
    for j in range(n):
        out[:, j] = state_inertia(model, j, q)
    return out


def state_inertia_matrix(model: StateDemand, q: np.ndarray) -> np.ndarray:
    """Return ``d tau_k / d qdd_j`` of the model at each ``q``, ``(K, n, n)`` (``[k, j]``)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    K, n = q.shape
    out = np.zeros((K, n, n))
    for j in range(n):
        d = base_inertia(model.base, q, j)
        full = np.zeros((K, model.scale.size))
        full[:, :d.shape[1]] = d
        full /= model.scale
        for k in range(n):
            idx = model.columns[k]
            if idx.size:
                out[:, k, j] = full[:, idx] @ model.coef[k]
    return out


def state_inertia(model: StateDemand, joint: int, q: np.ndarray) -> np.ndarray:
    """Return the identified effective inertia ``M_jj(q)`` of joint ``joint``, ``(K,)``, kg m^2."""
    idx = model.columns[joint]
    q = np.atleast_2d(np.asarray(q, dtype=float))
    if idx.size == 0:
        return np.full(q.shape[0], np.nan)
    d = base_inertia(model.base, q, joint)
    full = np.zeros((q.shape[0], model.scale.size))
    full[:, :d.shape[1]] = d
    out: np.ndarray = (full / model.scale)[:, idx] @ model.coef[joint]
    return out
