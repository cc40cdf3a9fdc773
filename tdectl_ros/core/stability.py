"""
Check Lemma 1: whether ``I - M(q)^-1 Mbar`` is a contraction where the robot goes.

The TDE error obeys, to first order, ``eps_k ~ (I - M(q)^-1 Mbar) eps_{k-1}``
(Hsia and Gao 1990; the paper's Lemma 1 asks ``||I - M^-1 Mbar|| < 1``).  The
spectral radius ``rho < 1`` is the condition for the delayed loop not to
oscillate at half the sampling rate; the induced 2-norm ``< 1`` is the
(sufficient, stricter) form printed in the paper.  Both are reported, with
the configuration where each is worst.
"""

from dataclasses import dataclass
from typing import cast, Optional, Sequence, Tuple, Union

import numpy as np

from .model import RobotModel

#: A diagonal of Mbar: a sequence or a ``(n,)`` array.
Diagonal = Union[Sequence[float], np.ndarray]

__all__ = ['Lemma1Report', 'check_lemma1', 'lemma1_matrix', 'spectral_radius',
           'workspace_grid']


@dataclass(frozen=True)
class Lemma1Report:
    """Worst values of ``rho(A)`` and ``||A||_2``, ``A = I - M(q)^-1 Mbar``."""

    max_spectral_radius: float
    worst_q_radius: Tuple[float, ...]
    max_norm: float
    worst_q_norm: Tuple[float, ...]
    n_points: int
    criterion: str = 'spectral_radius'

    @property
    def satisfied(self) -> bool:
        """Return True when the chosen criterion is below 1 at every point."""
        value = self.max_spectral_radius if self.criterion == 'spectral_radius' \
            else self.max_norm
        return bool(value < 1.0)

    def summary(self) -> str:
        """Human-readable verdict."""
        q_r = ', '.join(f'{v:+.3f}' for v in self.worst_q_radius)
        q_n = ', '.join(f'{v:+.3f}' for v in self.worst_q_norm)
        verdict = 'satisfied' if self.satisfied else 'VIOLATED'
        return (f'Lemma 1 ({self.criterion} < 1) {verdict} over {self.n_points} '
                f'configurations\n'
                f'  max spectral radius of I - M(q)^-1 Mbar: {self.max_spectral_radius:.4f} '
                f'at q = [{q_r}] rad\n'
                f'  max 2-norm of I - M(q)^-1 Mbar:          {self.max_norm:.4f} '
                f'at q = [{q_n}] rad')


def workspace_grid(lower: Sequence[float], upper: Sequence[float], points: int = 37
                   ) -> np.ndarray:
    """Full grid over joint ranges, shape ``(points**n, n)``."""
    axes = [np.linspace(lo, hi, points) for lo, hi in zip(lower, upper)]
    mesh = np.meshgrid(*axes, indexing='ij')
    return np.stack([m.ravel() for m in mesh], axis=-1)


def lemma1_matrix(model: RobotModel, mbar: Diagonal, q: np.ndarray) -> np.ndarray:
    """
    Return ``A(q) = I - M(q)^-1 Mbar`` at every row of ``q``.

    Parameters
    ----------
    model:
        The robot model (its :meth:`~RobotModel.mass_matrix`).
    mbar:
        The diagonal of the constant inertia estimate Mbar, ``(n,)``.
    q:
        Joint positions, ``(P, n)`` (a single ``(n,)`` row is accepted), rad.

    Returns
    -------
    numpy.ndarray
        ``(P, n, n)``; ``M^-1 Mbar`` is computed with a linear solve.

    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    mm = model.mass_matrix(q)
    mb = np.diag(np.asarray(mbar, dtype=float))
    return np.eye(mb.shape[0]) - np.linalg.solve(mm, np.broadcast_to(mb, mm.shape))


def spectral_radius(model: RobotModel, mbar: Diagonal, q: np.ndarray) -> np.ndarray:
    """
    Return the spectral radius of ``I - M(q)^-1 Mbar`` at every row of ``q`` (Lemma 1).

    Above 1 the time-delay estimate amplifies its own error from one sample to
    the next.  ``q`` is ``(P, n)``; the result is ``(P,)``.
    """
    return _radius(lemma1_matrix(model, mbar, q))


def _radius(a: np.ndarray) -> np.ndarray:
    """Spectral radius of each matrix of a ``(..., n, n)`` stack."""
    return cast(np.ndarray, np.max(np.abs(np.linalg.eigvals(a)), axis=-1))


def check_lemma1(model: RobotModel, mbar: Diagonal, q: np.ndarray, *,
                 criterion: str = 'spectral_radius',
                 mbar_scale: Optional[float] = None) -> Lemma1Report:
    """
    Evaluate ``A(q) = I - M(q)^-1 Mbar`` at every row of ``q`` (``(P, n)``).

    ``M^-1 Mbar`` is computed with a linear solve.  ``criterion`` selects which
    value decides :attr:`Lemma1Report.satisfied`: ``'spectral_radius'``
    (default) or ``'norm'`` (the paper's printed form).
    """
    if criterion not in ('spectral_radius', 'norm'):
        raise ValueError(f"criterion: expected 'spectral_radius' or 'norm', got {criterion!r}")
    q = np.atleast_2d(np.asarray(q, dtype=float))
    mb = np.asarray(mbar, dtype=float) * (1.0 if mbar_scale is None else mbar_scale)
    a = lemma1_matrix(model, mb, q)
    rho = _radius(a)
    norm = np.linalg.norm(a, ord=2, axis=(-2, -1))
    i_r, i_n = int(np.argmax(rho)), int(np.argmax(norm))
    return Lemma1Report(float(rho[i_r]), tuple(q[i_r].tolist()), float(norm[i_n]),
                        tuple(q[i_n].tolist()), int(q.shape[0]), criterion)
