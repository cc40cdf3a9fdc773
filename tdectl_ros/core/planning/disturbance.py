"""
Identification of persistent periodic disturbances from logged torques (pure functions).

What the state features of :mod:`.features` cannot explain of the applied
torque is, for a rigid arm, what depends on time: external disturbances.  A
persistent periodic disturbance is a sum of sinusoids whose frequencies need
not be related to the reference.  Their frequencies, shared by the joints
(each joint gets its own amplitudes and phases in :mod:`.demand`), are
identified together with the regression on the state, by separable least
squares (variable projection: Golub and Pereyra, 1973): for a trial
frequency ``w`` the regression on ``[basis, cos w t, sin w t]`` is linear, and
the frequency that explains most of what the ``basis`` leaves is kept.

1. *Projected periodogram.*  With ``Q`` an orthonormal basis of the columns
   of ``basis`` (and a constant), ``r = (I - Q Q^T) y`` and ``c~, s~`` the
   same projection of ``cos w t``, ``sin w t``::

       P(w) = sum_j  ||projection of r_j on span(c~, s~)||^2 / ||r_j||^2

   on a grid from one cycle per data span, ``2 pi / T``, to
   ``max_frequency``, spaced ``pi / (2 T)`` (four points per resolution width
   ``2 pi / T``).  On uniformly spaced samples every term comes from
   zero-padded FFTs of ``r``, of the columns of ``Q`` and of a constant.
2. *Greedy picking.*  The highest peak outside the frequencies already
   picked and outside ``exclude`` (e.g. the harmonics ``basis`` already
   carries) is refined by successive parabolic interpolation of the same
   objective, computed exactly, within about one grid step; its projected
   sinusoids join ``Q`` and the next peak is searched.
3. *Joint refinement.*  Each frequency is refined once more with all the
   others in ``Q`` (a peak picked first was located beside the leakage of
   those picked after it).

Without ``basis`` this is the classic sequential estimate of sinusoids in
noise (the periodogram's peak is the maximum-likelihood frequency of one
sinusoid in white noise: Rife and Boorstyn, 1974; Stoica and Moses, *Spectral
Analysis of Signals*, 2005, Ch. 4).  It is deterministic (no random start) and
its result can be checked against a known signal
(``test/core/planning/test_disturbance.py``).
"""

from dataclasses import dataclass
import math
from typing import Callable, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ['FrequencyEstimate', 'estimate_frequencies', 'sinusoid_basis', 'frequency_grid']


@dataclass(frozen=True)
class FrequencyEstimate:
    """
    Disturbance frequencies identified from logged data.

    Attributes
    ----------
    frequencies:
        Angular frequencies, rad/s, in the order they were picked (the
        strongest first).
    amplitudes:
        ``(K, n)`` amplitude of each sinusoid per column of the data, in
        the data's unit, as fitted when it was picked.
    resolution:
        ``2 pi / T`` of the data span ``T``, rad/s: two frequencies closer
        than this are not told apart.

    """

    frequencies: Tuple[float, ...]
    amplitudes: np.ndarray
    resolution: float


def sinusoid_basis(t: np.ndarray, frequencies: Sequence[float]) -> np.ndarray:
    """Return ``[cos w_1 t, sin w_1 t, cos w_2 t, ...]``, shape ``(K, 2 len(frequencies))``."""
    t = np.asarray(t, dtype=float)
    w = np.asarray(frequencies, dtype=float)
    phase = t[:, None] * w[None, :]
    out = np.empty((t.size, 2 * w.size))
    out[:, 0::2] = np.cos(phase)
    out[:, 1::2] = np.sin(phase)
    return out


def frequency_grid(span: float, max_frequency: float) -> np.ndarray:
    """
    Return the periodogram grid for data spanning ``span`` seconds, rad/s.

    ``k pi / (2 T)`` for ``k >= 4`` (from one cycle per span) up to
    ``max_frequency``.
    """
    step = 0.5 * math.pi / span
    return step * np.arange(4, int(math.floor(max_frequency / step + 1e-9)) + 1)


def _decimate(t: np.ndarray, arrays: Sequence[np.ndarray], max_frequency: float
              ) -> Tuple[np.ndarray, List[np.ndarray]]:
    """
    Average groups of ``m`` consecutive samples, ``m`` as large as keeps ``max_frequency``.

    A mean over ``m`` samples of spacing ``h`` scales a sinusoid of frequency
    ``w`` by ``sinc(w m h / 2)``; ``m h <= pi / (4 w_max)`` keeps that above
    0.97 up to ``max_frequency``, keeps ``2 w_max`` below half the Nyquist
    frequency and makes the search ``m`` times cheaper.  The newest samples
    are kept whole (a remainder is dropped at the start).
    """
    h = float(np.median(np.diff(t)))
    m = max(1, int(math.floor(math.pi / (4.0 * max_frequency * h) + 1e-9)))
    usable = (t.size // m) * m
    if m == 1 or usable < 8 * m:
        return t, list(arrays)
    start = t.size - usable
    tt = t[start:].reshape(-1, m).mean(axis=1)
    out = [a[start:].reshape((-1, m) + a.shape[1:]).mean(axis=1) for a in arrays]
    return tt, out


def _orthonormal(columns: np.ndarray) -> np.ndarray:
    """Return an orthonormal basis of the span of ``columns`` (rank-revealing SVD)."""
    if columns.shape[1] == 0:
        return columns
    norms = np.sqrt(np.sum(columns * columns, axis=0))
    norms[norms <= 0.0] = 1.0
    U, sv, _ = np.linalg.svd(columns / norms, full_matrices=False)
    keep = sv > 1e-9 * max(float(sv[0]), 1e-300)
    return U[:, keep]


class _Sums:
    """
    The sums ``sum x cos(w t)``, ``sum x sin(w t)`` on the grid, for any column ``x``.

    Uniform samples use a zero-padded FFT whose bins are the grid's points;
    others the explicit sums.
    """

    def __init__(self, t: np.ndarray, grid: np.ndarray):
        self.t = t
        self.grid = grid
        h = np.diff(t)
        dt = float(h.mean())
        self.fft = False
        if float(np.max(np.abs(h - dt))) <= 1e-6 * dt and grid.size > 1:
            nfft = int(round(2.0 * math.pi / (dt * (grid[1] - grid[0]))))
            k = np.rint(grid * dt * nfft / (2.0 * math.pi)).astype(int)
            on_grid = np.allclose(2.0 * math.pi * k / (dt * nfft), grid, rtol=1e-9, atol=0.0)
            if 2 * k[-1] <= nfft // 2 and on_grid:
                self.fft = True
                self.nfft, self.k = nfft, k
                self.rot = np.exp(-1j * grid * t[0])
                self.rot2 = np.exp(-2j * grid * t[0])
        if not self.fft:
            phase = np.outer(grid, t)
            self.C, self.S = np.cos(phase), np.sin(phase)

    def __call__(self, x: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Return ``(sum x cos, sum x sin)``, each ``(G,) + x.shape[1:]``."""
        if not self.fft:
            return self.C @ x, self.S @ x
        z = np.fft.rfft(x, n=self.nfft, axis=0)[self.k]
        z = z * self.rot.reshape((-1,) + (1,) * (x.ndim - 1))
        return z.real, -z.imag

    def squares(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return ``sum cos^2, sum sin^2, sum cos sin`` on the grid."""
        if not self.fft:
            return (np.sum(self.C * self.C, axis=1), np.sum(self.S * self.S, axis=1),
                    np.sum(self.C * self.S, axis=1))
        z = np.fft.rfft(np.ones(self.t.size), n=self.nfft)[2 * self.k] * self.rot2
        half = 0.5 * self.t.size
        return half + 0.5 * z.real, half - 0.5 * z.real, -0.5 * z.imag


def _explained(cc: np.ndarray, ss: np.ndarray, cs: np.ndarray, cr: np.ndarray,
               sr: np.ndarray, energy: np.ndarray) -> np.ndarray:
    """Return ``sum_j`` (share of ``r_j`` explained by two regressors), from their sums."""
    det = cc * ss - cs * cs
    good = det > 1e-12 * np.maximum(cc * ss, 1e-300)
    det = np.where(good, det, 1.0)
    num = (ss[..., None] * cr * cr - 2.0 * cs[..., None] * cr * sr + cc[..., None] * sr * sr)
    share = num / det[..., None] / energy
    return np.where(good, np.sum(share, axis=-1), 0.0)


def _objective(t: np.ndarray, Q: np.ndarray, r: np.ndarray, energy: np.ndarray
               ) -> Callable[[float], float]:
    """Return ``w -> share of r explained by cos w t, sin w t projected out of Q`` (exact)."""
    def f(w: float) -> float:
        c = np.cos(w * t)
        s = np.sin(w * t)
        qc, qs = Q.T @ c, Q.T @ s
        cc = np.array(c @ c - qc @ qc)
        ss = np.array(s @ s - qs @ qs)
        cs = np.array(c @ s - qc @ qs)
        return float(_explained(cc, ss, cs, c @ r, s @ r, energy))
    return f


def _with_sinusoids(Q: np.ndarray, t: np.ndarray, frequencies: Sequence[float]) -> np.ndarray:
    """Return ``Q`` extended by an orthonormal basis of the sinusoids projected out of it."""
    for w in frequencies:
        c, s = np.cos(w * t), np.sin(w * t)
        new = np.stack([c - Q @ (Q.T @ c), s - Q @ (Q.T @ s)], axis=1)
        Q = np.hstack([Q, _orthonormal(new)])
    return Q


def _refine(f: Callable[[float], float], centre: float, step: float, iterations: int) -> float:
    """
    Maximise ``f`` near ``centre`` by successive parabolic interpolation.

    The bracket ``centre -+ step`` is moved (at most twice) until its middle
    point is the highest, then shrunk: each step replaces an end by the
    vertex of the parabola through the three points (a golden-section point
    of the larger half when the vertex falls outside the bracket).
    """
    x0, x1, x2 = centre - step, centre, centre + step
    f0, f1, f2 = -f(x0), -f(x1), -f(x2)
    for _ in range(2):
        if f0 < f1 and f0 <= f2:
            x0, x1, x2, f1, f2 = x0 - step, x0, x1, f0, f1
            f0 = -f(x0)
        elif f2 < f1 and f2 < f0:
            x0, x1, x2, f0, f1 = x1, x2, x2 + step, f1, f2
            f2 = -f(x2)
        else:
            break
    if not (f1 <= f0 and f1 <= f2):
        return x1 if f1 <= min(f0, f2) else (x0 if f0 < f2 else x2)
    for _ in range(iterations):
        d0, d2 = x1 - x0, x2 - x1
        num = d0 * d0 * (f1 - f2) - d2 * d2 * (f1 - f0)
        den = d0 * (f1 - f2) + d2 * (f1 - f0)
        v = x1 - 0.5 * num / den if den != 0.0 else x1
        tiny = 1e-4 * (x2 - x0)
        if not (x0 + tiny < v < x2 - tiny):
            v = x1 + 0.381966 * (d2 if d2 > d0 else -d0)
        elif abs(v - x1) < tiny:
            v = x1 + (tiny if d2 > d0 else -tiny)
        fv = -f(v)
        if v < x1:
            if fv < f1:
                x2, f2, x1, f1 = x1, f1, v, fv
            else:
                x0, f0 = v, fv
        else:
            if fv < f1:
                x0, f0, x1, f1 = x1, f1, v, fv
            else:
                x2, f2 = v, fv
        if x2 - x0 < 1e-7 * step:
            break
    return x1


def estimate_frequencies(t: np.ndarray, y: np.ndarray, count: int, *, max_frequency: float,
                         basis: Optional[np.ndarray] = None, exclude: Sequence[float] = (),
                         refine_iterations: int = 5) -> FrequencyEstimate:
    """
    Identify up to ``count`` sinusoids shared by the columns of ``y``, beside ``basis``.

    Parameters
    ----------
    t:
        ``(K,)`` sample times, s, increasing.
    y:
        ``(K, n)`` data (one column per joint), e.g. the applied torques.
    count:
        Largest number of frequencies returned.
    max_frequency:
        Highest frequency searched, rad/s.
    basis:
        ``(K, p)`` regressors fitted together with the sinusoids (the state
        features); ``None``: a constant only.
    exclude:
        Frequencies not to pick (within one resolution width), rad/s.
    refine_iterations:
        Parabolic-interpolation steps per refinement.

    Returns
    -------
    FrequencyEstimate
        Fewer than ``count`` frequencies when the data span less than a
        cycle of the lowest frequency or nothing is left to explain.

    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    n = y.shape[1]
    empty = FrequencyEstimate((), np.zeros((0, n)), math.inf)
    if count <= 0 or t.size < 8 or t[-1] <= t[0]:
        return empty
    cols = np.ones((t.size, 1)) if basis is None else np.hstack([np.ones((t.size, 1)), basis])
    t, (y, cols) = _decimate(t, (y, cols), max_frequency)
    span = float(t[-1] - t[0])
    grid = frequency_grid(span, max_frequency)
    if grid.size < 2 or t.size < 8:
        return empty
    resolution = 2.0 * math.pi / span
    step = float(grid[1] - grid[0])
    Q = _orthonormal(cols)
    if Q.shape[1] >= t.size - 2:
        return empty
    r = y - Q @ (Q.T @ y)
    energy = np.sum(r * r, axis=0)
    if not np.any(energy > 1e-24 * max(float(np.sum(y * y)), 1e-300)):
        return empty
    energy = np.maximum(energy, 1e-30 * float(energy.max()))
    sums = _Sums(t, grid)
    cc0, ss0, cs0 = sums.squares()
    qc, qs = sums(Q)                  # (G, p): sums of each column of Q times cos, sin
    blocked = np.zeros(grid.size, dtype=bool)
    for w in exclude:
        blocked |= np.abs(grid - w) < resolution
    picked: List[float] = []
    amplitudes: List[np.ndarray] = []
    for _ in range(count):
        cr, sr = sums(r)
        cc = cc0 - np.sum(qc * qc, axis=1)
        ss = ss0 - np.sum(qs * qs, axis=1)
        cs = cs0 - np.sum(qc * qs, axis=1)
        power = _explained(cc, ss, cs, cr, sr, energy)
        power[blocked] = -1.0
        k = int(np.argmax(power))
        if power[k] <= 1e-9:
            break
        w = _refine(_objective(t, Q, r, energy), float(grid[k]), step, refine_iterations)
        c, s = np.cos(w * t), np.sin(w * t)
        new = np.stack([c - Q @ (Q.T @ c), s - Q @ (Q.T @ s)], axis=1)
        extra = _orthonormal(new)
        fit = extra @ (extra.T @ r)
        amplitudes.append(np.sqrt(2.0 * np.mean(fit * fit, axis=0)))
        r = r - fit
        Q = np.hstack([Q, extra])
        ec, es = sums(extra)
        qc, qs = np.hstack([qc, ec]), np.hstack([qs, es])
        picked.append(float(w))
        blocked |= np.abs(grid - w) < resolution
    if len(picked) > 1:               # each frequency once more, beside all the others
        Q0 = _orthonormal(cols)
        for i in range(len(picked)):
            others = [w for j, w in enumerate(picked) if j != i]
            Qi = _with_sinusoids(Q0, t, others)
            ri = y - Qi @ (Qi.T @ y)
            picked[i] = _refine(_objective(t, Qi, ri, energy), picked[i], 0.5 * step,
                                refine_iterations)
    amp = np.array(amplitudes) if amplitudes else np.zeros((0, n))
    return FrequencyEstimate(tuple(picked), amp, resolution)
