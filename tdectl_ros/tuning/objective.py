"""
The objective ``tdectl tune`` minimises.

For a candidate scored on ``K`` perturbed plants ``k`` (joints ``i``)::

    score = (1 / K) sum_k sum_i [ w_e RMSE_ki + w_c max(0, C_ki / C*_ki - 1) ]

(``aggregate='mean'``, the default), or the largest of the ``K`` plant terms
(``aggregate='worst'``, ``--aggregate worst``): a candidate is then only as
good as its worst plant, which trades the median for the tail.

* ``RMSE_ki``: the RMSE of joint ``i`` over the settling window
  ``t >= settle`` (``rmse_settled`` of :mod:`tdectl_ros.core.metrics`), rad;
* ``C_ki``: the chattering index of the applied torque (total variation per
  second, :mod:`tdectl_ros.core.metrics`), N m/s;
* ``C*_ki``: the chattering index of the clipped inverse-dynamics torque
  along the reference on plant ``k`` (with its disturbance), the smooth
  torque an ideal tracker inside the limits would apply
  (:func:`tdectl_ros.analysis.anticipation.clipped_ideal_torque`), floored at
  ``reference_floor`` (1 N m/s: the ideal torque of a constant reference does
  not vary at all);
* ``w_e`` (``--rmse-weight``, default 1000 per rad: the RMSE counts in mrad)
  and ``w_c`` (``--chatter-weight``, default 10: a torque that varies twice as
  much as the ideal one costs as much as 10 mrad of RMSE).  Chattering up to
  the ideal torque's is free; the penalty rewards no torque smoother than it.

A plant on which the loop diverged (a NaN metric) scores
:data:`DIVERGED` for it instead of its sum.  Lower is better.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ['Objective', 'DIVERGED', 'AGGREGATES']

#: Score of a plant on which the closed loop diverged.
DIVERGED = 1.0e6
#: How the plant terms of a candidate are combined into its score.
AGGREGATES = ('mean', 'worst')


@dataclass(frozen=True)
class Objective:
    """Weights and window of the objective (module docstring)."""

    settle: float = 1.0
    rmse_weight: float = 1000.0
    chatter_weight: float = 10.0
    reference_floor: float = 1.0
    aggregate: str = 'mean'

    def __post_init__(self):
        if self.aggregate not in AGGREGATES:
            raise ValueError(f'objective: expected aggregate one of {", ".join(AGGREGATES)}, '
                             f'got {self.aggregate!r}')
        for name in ('settle', 'rmse_weight', 'chatter_weight'):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ValueError(f'objective: expected {name} >= 0, got {value!r}')
        if not (np.isfinite(self.reference_floor) and self.reference_floor > 0.0):
            raise ValueError(f'objective: expected reference_floor > 0, got '
                             f'{self.reference_floor!r}')

    def per_plant(self, rmse_settled: np.ndarray, chattering: np.ndarray,
                  reference_chattering: np.ndarray) -> np.ndarray:
        """
        Return each plant's term ``sum_i [...]``, shape ``(..., K)`` from ``(..., K, n)`` arrays.

        ``reference_chattering`` broadcasts against the others (``(K, n)``
        for the same plants under every candidate).
        """
        e = np.asarray(rmse_settled, dtype=float)
        c = np.asarray(chattering, dtype=float)
        ref = np.maximum(np.asarray(reference_chattering, dtype=float), self.reference_floor)
        with np.errstate(invalid='ignore', divide='ignore'):
            excess = np.maximum(0.0, c / ref - 1.0)
        total = (self.rmse_weight * e + self.chatter_weight * excess).sum(axis=-1)
        return np.where(np.isfinite(total), total, DIVERGED)

    def score(self, rmse_settled: np.ndarray, chattering: np.ndarray,
              reference_chattering: np.ndarray) -> np.ndarray:
        """Return the score: :meth:`combine` of :meth:`per_plant` (over axis -1)."""
        return self.combine(self.per_plant(rmse_settled, chattering, reference_chattering))

    def combine(self, per_plant: np.ndarray) -> np.ndarray:
        """Return the mean or the largest (``aggregate``) of the plant terms, axis -1."""
        per = np.asarray(per_plant, dtype=float)
        return per.mean(axis=-1) if self.aggregate == 'mean' else per.max(axis=-1)

    def text(self) -> str:
        """Return the objective in one line."""
        how = 'mean' if self.aggregate == 'mean' else 'worst'
        return (f'{how} over the plants of sum_joints [{self.rmse_weight:g}/rad * RMSE(t >= '
                f'{self.settle:g} s) + {self.chatter_weight:g} * max(0, C / C_ideal - 1)], '
                'C = chattering index of the applied torque, C_ideal = that of the clipped '
                'inverse-dynamics torque along the reference')
