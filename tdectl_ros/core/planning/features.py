"""
Features of the robot's state that span rigid-body dynamics and friction (no model).

The joint torques of a serial arm of rigid links with revolute joints are
linear in a fixed set of functions of ``(q, qd, qdd)`` (the regressor form
``tau = Y(q, qd, qdd) theta`` of Slotine and Li, 1987)::

    tau = M(q) qdd + C(q, qd) qd + G(q) + F(qd)

* ``M`` and ``C`` do not depend on the first joint's angle (turning the whole
  arm about the first axis does not change its kinetic energy); they are
  sums of products of the sines and cosines of the other joints' angles;
* ``G`` is a sum of sines and cosines of the joint angles and their sums;
* ``C qd`` is quadratic in the velocities;
* friction is a function of each joint's own velocity (viscous, Coulomb).

This module builds a generic set of such features, the same for every joint
torque, from the trigonometric terms of single joint angles and of sums and
differences of neighbouring ones (first harmonics; joints are numbered from
the base)::

    T(q)     = [1, cos q_j, sin q_j, cos(q_j +- q_j+1), sin(q_j +- q_j+1)]    (all joints)
    T'(q)    = the same without the terms of joint 1
    features = [ T(q),                                 gravity and position friction
                 qdd_j T'(q)          (every j),       inertia
                 qd_j qd_k T'(q)      (every j <= k),  Coriolis and centrifugal
                 qd_j, tanh(qd_j / v_c)  (every j) ]   viscous and Coulomb friction

For two joints that is 9 + 6 + 9 + 4 = 28 features; they span the dynamics of
the planar two-link arm exactly, and of most arms of two or three joints to
the first harmonic.  The torques are linear in ``qdd``, so the inertia the
planner needs is the difference of two feature rows (:func:`inertia_rows`).

Nothing here knows a robot: the coefficients are fitted from logged data
(:mod:`.demand`).
"""

from typing import List, Sequence, Tuple

import numpy as np

__all__ = ['feature_count', 'state_features', 'inertia_rows', 'inertia_trig', 'COULOMB_SPEED',
           'feature_blocks']

#: Velocity scale of the smoothed Coulomb friction ``tanh(qd / v_c)``, rad/s.
COULOMB_SPEED = 0.05


def _angle_terms(n: int, skip_first: bool) -> List[Tuple[Tuple[int, int], ...]]:
    """Return the angle combinations of the trigonometric terms, as (joint, sign) tuples."""
    first = 1 if skip_first else 0
    combos: List[Tuple[Tuple[int, int], ...]] = [((j, 1),) for j in range(first, n)]
    for j in range(first, n - 1):
        combos.append(((j, 1), (j + 1, 1)))
        combos.append(((j, 1), (j + 1, -1)))
    return combos


def _trig(q: np.ndarray, combos: Sequence[Sequence[Tuple[int, int]]]) -> np.ndarray:
    """Return ``[1, cos a_1, sin a_1, ...]`` for the angle combinations, ``(K, 1 + 2 m)``."""
    out = np.empty((q.shape[0], 1 + 2 * len(combos)))
    out[:, 0] = 1.0
    for c, combo in enumerate(combos):
        angle = np.zeros(q.shape[0])
        for j, sign in combo:
            angle = angle + sign * q[:, j]
        out[:, 1 + 2 * c] = np.cos(angle)
        out[:, 2 + 2 * c] = np.sin(angle)
    return out


def feature_blocks(n: int) -> Tuple[int, int, int, int]:
    """Return the sizes of the blocks (gravity, inertia, velocity products, friction)."""
    t_all = 1 + 2 * len(_angle_terms(n, False))
    t_in = 1 + 2 * len(_angle_terms(n, True))
    return t_all, n * t_in, (n * (n + 1) // 2) * t_in, 2 * n


def feature_count(n: int) -> int:
    """Return the number of state features of an arm of ``n`` joints."""
    return sum(feature_blocks(n))


def state_features(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """
    Return the state features of each row of ``(q, qd, qdd)``, ``(K, F)``.

    ``q``, ``qd``, ``qdd`` are ``(K, n)`` (rad, rad/s, rad/s^2); the order of
    the columns is that of the module docstring.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    qd = np.atleast_2d(np.asarray(qd, dtype=float))
    qdd = np.atleast_2d(np.asarray(qdd, dtype=float))
    K, n = q.shape
    t_all = _trig(q, _angle_terms(n, False))
    t_in = _trig(q, _angle_terms(n, True))
    m = t_in.shape[1]
    g, i_, v, f = feature_blocks(n)
    out = np.empty((K, g + i_ + v + f))
    out[:, :g] = t_all
    col = g
    for j in range(n):
        out[:, col:col + m] = qdd[:, j:j + 1] * t_in
        col += m
    for j in range(n):
        for k in range(j, n):
            out[:, col:col + m] = (qd[:, j] * qd[:, k])[:, None] * t_in
            col += m
    out[:, col:col + n] = qd
    out[:, col + n:col + 2 * n] = np.tanh(qd / COULOMB_SPEED)
    return out


def inertia_trig(q: np.ndarray) -> np.ndarray:
    """Return ``T'(q)``, the factor of each acceleration in the inertia block, ``(K, m)``."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return _trig(q, _angle_terms(q.shape[1], True))


def inertia_rows(q: np.ndarray, joint: int) -> np.ndarray:
    """
    Return ``d features / d qdd_joint`` at each row of ``q``, ``(K, F)``.

    A torque coefficient row ``theta`` then gives the effective inertia
    ``M_i,joint(q) = inertia_rows(q, joint) @ theta_i``.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    K, n = q.shape
    t_in = _trig(q, _angle_terms(n, True))
    m = t_in.shape[1]
    g = feature_blocks(n)[0]
    out = np.zeros((K, feature_count(n)))
    out[:, g + joint * m:g + (joint + 1) * m] = t_in
    return out
