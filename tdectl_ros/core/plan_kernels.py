"""
The per-step kernels of law ``anticipating``: logging, the plan in force, the fused step.

Like :mod:`tdectl_ros.core.kernels`: plain Python over indexable containers
of floats, ``math`` only, one source for two executors (CPython on numpy
arrays, or compiled by numba: the ``anticipate`` group of
:mod:`tdectl_ros.core.backend`).  The operations are those of the numpy code
they replaced, in the same order, so the numbers are the same to the bit on
both executors (``test/core/test_anticipating.py``).

What the control step of :class:`~tdectl_ros.core.laws.anticipating.AnticipatingController`
does, per member of ``m = B n`` joint values (flat, member-major):

* :func:`_plan_eval`: the deviation ``e``, its velocity and acceleration of
  the plan in force at ``t`` (the packed plan ``PL``, see :data:`PL_EDGES`),
  and the cell it is in;
* :func:`_log_step`: the measured position, velocity, acceleration (centred
  differences at ``t - L``) and the applied torque added to the cell being
  accumulated; a completed cell goes to the ring buffers (:func:`log_flush`);
* :func:`_finish`: the delay line and the step counter moved on;
* :func:`bound_anticipating_step`: all of it around the tracker's step
  (``LAW``, bound at compile time), with the inputs checked and the reference
  evaluated: the real-time step of one robot, one call;
* :func:`plan_eval`, :func:`log_step`, :func:`finish`: the first three as
  entry points, for the numpy path around the tracker (``step_arrays``).

Layouts.  ``A`` holds the scalars (``A_*``), ``V`` the per-joint vectors, ``m``
values each (``V_*`` block indices), ``LT`` the cells' times ``(cap,)`` and
``LU``, ``LA``, ``LQ``, ``LQD`` their torque, acceleration, position and
velocity, ``(cap, m)`` flat.  ``X`` is the fused step's scratch (:data:`X_LEN`
blocks of ``n``).
"""

import math
from typing import Any, cast

from .kernels import input_error, LawStep, NROWS, R_ERROR, R_U, R_YD, R_YD_DOT, \
    ref_eval

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

Vec = Any

# -- A: the scalars -------------------------------------------------------------------------
A_K = 0            # steps since the reset
A_TRESET = 1       # time of the reset, s
A_T1 = 2           # time of the last step, s
A_T2 = 3           # time of the step before, s
A_CELL = 4         # index of the cell being accumulated
A_ACCT = 5         # sum of the times in it
A_ACCN = 6         # number of samples in it
A_LEN = 7          # completed cells in the ring buffers
A_HEAD = 8         # where the next completed cell goes
A_GRID = 9         # cell length, s
A_USEU = 10        # 1: the logged torque is the reported effort when there is one
A_J = 11           # the plan's cell at the last step (-1: no plan in force)
A_LEN_ALL = 12

# -- V: blocks of m values -----------------------------------------------------------------
V_Q1 = 0           # q at the last step
V_Q2 = 1           # q at the step before
V_ULAST = 2        # torque over the last interval (applied or reported), N m
V_UAPP = 3         # the torque this law returned at the last step, N m
V_ACCU = 4         # sums of the cell being accumulated: torque, acceleration, position,
V_ACCA = 5         # velocity
V_ACCQ = 6
V_ACCQD = 7
V_BLOCKS = 8

# -- PL: a plan ------------------------------------------------------------------------------
PL_ON = 0          # 1: a plan is in force
PL_T0 = 1          # its start time, s
PL_N = 2           # its number of cells N
PL_NJ = 3          # number of reference jumps in it
#: Then the ``N + 1`` cell boundaries after the start, ``e`` and ``ed`` at them
#: (``(m, N + 1)``), ``w`` per cell (``(m, N)``), and per jump ``(c, time, dy, dv)``.
PL_EDGES = 4
PL_JUMP = 4

# -- X: the fused step's scratch, blocks of n --------------------------------------------------
X_YD = 0           # the reference and its two derivatives at t
X_E = 3            # the plan's deviation, velocity, acceleration
X_R = 6            # the reference the tracker follows (yd + e, ...)
X_LEN = 9

#: The tracker's step in a compiled copy of :func:`bound_anticipating_step` (set in
#: the copy's globals; ``None`` here, where nothing calls it).
LAW = cast(LawStep, None)


def _plan_eval(PL: Vec, t: float, m: int, e: Vec, ed: Vec, w: Vec) -> int:
    """
    Write ``(e, ed, w)`` of the plan at ``t`` (the reference's jumps in it); return its cell.

    Returns -1, writing nothing, when no plan is in force at ``t`` (before
    its start or after its last cell).
    """
    if PL[PL_ON] == 0.0:
        return -1
    N = int(PL[PL_N])
    rel = t - PL[PL_T0]
    x = rel + 1e-9                 # the cell: bisect_right over the boundaries, minus one
    lo = 0
    hi = N + 1
    while lo < hi:
        mid = (lo + hi) // 2
        if x < PL[PL_EDGES + mid]:
            hi = mid
        else:
            lo = mid + 1
    j = lo - 1
    if rel < -1e-9 or j >= N:
        return -1
    tau = rel - PL[PL_EDGES + j]
    oe = PL_EDGES + N + 1
    oed = oe + m * (N + 1)
    ow = oed + m * (N + 1)
    for c in range(m):
        wc = PL[ow + c * N + j]
        e[c] = PL[oe + c * (N + 1) + j] + PL[oed + c * (N + 1) + j] * tau + 0.5 * wc * tau * tau
        ed[c] = PL[oed + c * (N + 1) + j] + wc * tau
        w[c] = wc
    oj = ow + m * N
    for r in range(int(PL[PL_NJ])):
        row = oj + PL_JUMP * r
        tj = PL[row + 1]
        if t >= tj:
            c = int(PL[row])
            e[c] -= PL[row + 2] + PL[row + 3] * (t - tj)
            ed[c] -= PL[row + 3]
    return j


def log_flush(A: Vec, V: Vec, LT: Vec, LU: Vec, LA: Vec, LQ: Vec, LQD: Vec, m: int) -> None:
    """Move the cell being accumulated (its means) to the ring buffers; nothing if empty."""
    if A[A_ACCN] == 0.0:
        return
    cap = len(LT)
    i = int(A[A_HEAD])
    inv = 1.0 / A[A_ACCN]
    LT[i] = A[A_ACCT] * inv
    o = i * m
    for c in range(m):
        LU[o + c] = V[V_ACCU * m + c] * inv
        LA[o + c] = V[V_ACCA * m + c] * inv
        LQ[o + c] = V[V_ACCQ * m + c] * inv
        LQD[o + c] = V[V_ACCQD * m + c] * inv
        V[V_ACCU * m + c] = 0.0
        V[V_ACCA * m + c] = 0.0
        V[V_ACCQ * m + c] = 0.0
        V[V_ACCQD * m + c] = 0.0
    A[A_HEAD] = (i + 1) % cap
    A[A_LEN] = min(A[A_LEN] + 1.0, float(cap))
    A[A_ACCT] = 0.0
    A[A_ACCN] = 0.0


def _log_step(A: Vec, V: Vec, LT: Vec, LU: Vec, LA: Vec, LQ: Vec, LQD: Vec, t: float, q: Vec,
              um: Vec, has_um: int, m: int) -> None:
    """
    Log the sample ``q`` at ``t``: the state at ``t - L`` and the torque applied around it.

    The torque over the last interval is the reported ``um`` when
    ``has_um`` and ``A[A_USEU]``, else the one this law returned.  Nothing is
    logged for the first two steps after a reset, without ring buffers, or
    when an interval is not positive.
    """
    use_um = has_um != 0 and A[A_USEU] != 0.0
    t1 = A[A_T1]
    t2 = A[A_T2]
    if len(LT) > 0 and A[A_K] >= 2.0:
        h1 = t - t1
        h2 = t1 - t2
        if h1 > 0.0 and h2 > 0.0:
            cell = math.floor((t1 - A[A_TRESET]) / A[A_GRID] + 1e-9)
            if cell != A[A_CELL]:
                log_flush(A, V, LT, LU, LA, LQ, LQD, m)
                A[A_CELL] = cell
            s1 = 1.0 / h1
            s2 = 1.0 / h2
            s12 = 2.0 / (h1 + h2)
            sv = 1.0 / (h1 + h2)
            for c in range(m):
                q1 = V[V_Q1 * m + c]
                q2 = V[V_Q2 * m + c]
                d1 = (q[c] - q1) * s1
                d2 = (q1 - q2) * s2
                V[V_ACCA * m + c] += (d1 - d2) * s12
                V[V_ACCQD * m + c] += (q[c] - q2) * sv
                V[V_ACCQ * m + c] += q1
                u_now = um[c] if use_um else V[V_UAPP * m + c]
                V[V_ACCU * m + c] += (V[V_ULAST * m + c] + u_now) * 0.5
            A[A_ACCT] += t1
            A[A_ACCN] += 1.0
    for c in range(m):
        V[V_ULAST * m + c] = um[c] if use_um else V[V_UAPP * m + c]


def _finish(A: Vec, V: Vec, t: float, q: Vec, U: Vec, u0: int, m: int) -> None:
    """End the step at ``t``: ``U[u0:u0 + m]`` was applied, the delay line moves on."""
    for c in range(m):
        V[V_UAPP * m + c] = U[u0 + c]
        V[V_Q2 * m + c] = V[V_Q1 * m + c]
        V[V_Q1 * m + c] = q[c]
    A[A_T2] = A[A_T1]
    A[A_T1] = t
    A[A_K] += 1.0


# -- the entry points of group ``anticipate`` (the numpy path: ``step_arrays``) ----------------
# Thin wrappers: a function compiled as an entry (an explicit signature) is never also a
# callee (typed by its callers) of another entry, so each compiled copy has one role.
def plan_eval(PL: Vec, t: float, m: int, e: Vec, ed: Vec, w: Vec) -> int:
    """Return the cell at ``t`` (-1: none) and write ``(e, ed, w)`` (:func:`_plan_eval`)."""
    return _plan_eval(PL, t, m, e, ed, w)


def log_step(A: Vec, V: Vec, LT: Vec, LU: Vec, LA: Vec, LQ: Vec, LQD: Vec, t: float, q: Vec,
             um: Vec, has_um: int, m: int) -> None:
    """Log the sample ``q`` at ``t`` (:func:`_log_step`)."""
    _log_step(A, V, LT, LU, LA, LQ, LQD, t, q, um, has_um, m)


def finish(A: Vec, V: Vec, t: float, q: Vec, U: Vec, u0: int, m: int) -> None:
    """End the step at ``t`` (:func:`_finish`)."""
    _finish(A, V, t, q, U, u0, m)


def bound_anticipating_step(P: Vec, MP: Vec, S: Vec, R: Vec, t: float, q: Vec, qd: Vec,
                            has_qd: int, um: Vec, has_um: int, n: int, OUT: Vec, SAT: Vec,
                            W: Vec, A: Vec, V: Vec, LT: Vec, LU: Vec, LA: Vec, LQ: Vec,
                            LQD: Vec, PL: Vec, X: Vec) -> int:
    """
    One control period of law ``anticipating`` for one robot, the tracker ``LAW`` bound.

    Checks the inputs (nothing changed on a non-finite one, nor when the
    tracker refuses the sample: it steps before anything of the law's own
    changes), evaluates the reference and the plan in force at ``t``,
    steps the tracker on ``yd + e``, logs the sample and moves the delay line
    on.  ``OUT`` has :data:`~tdectl_ros.core.kernels.NROWS` rows and one more:
    the plan's deviation ``e``; its rows ``yd``, ``yd_dot`` and ``error`` are
    those of the reference itself.  ``A[A_J]`` is the plan's cell (-1: none).
    """
    code = input_error(q, qd, has_qd, um, has_um, n)
    if code != 0:
        return code
    yd = X[X_YD * n:(X_YD + 1) * n]
    ydd = X[(X_YD + 1) * n:(X_YD + 2) * n]
    yddd = X[(X_YD + 2) * n:(X_YD + 3) * n]
    e = X[X_E * n:(X_E + 1) * n]
    ed = X[(X_E + 1) * n:(X_E + 2) * n]
    w = X[(X_E + 2) * n:(X_E + 3) * n]
    r = X[X_R * n:(X_R + 1) * n]
    rd = X[(X_R + 1) * n:(X_R + 2) * n]
    rdd = X[(X_R + 2) * n:(X_R + 3) * n]
    ref_eval(R, n, t, yd, ydd, yddd)
    j = _plan_eval(PL, t, n, e, ed, w)
    for i in range(n):
        if j < 0:
            e[i] = 0.0
            r[i] = yd[i]
            rd[i] = ydd[i]
            rdd[i] = yddd[i]
        else:
            r[i] = yd[i] + e[i]
            rd[i] = ydd[i] + ed[i]
            rdd[i] = yddd[i] + w[i]
    status = LAW(P, MP, S, t, q, qd, has_qd, r, rd, rdd, 0, um, has_um, n, OUT, 0, SAT, 0, W)
    if status != 0:
        return status
    for i in range(n):
        OUT[R_YD * n + i] = yd[i]
        OUT[R_YD_DOT * n + i] = ydd[i]
        OUT[R_ERROR * n + i] = q[i] - yd[i]
        OUT[NROWS * n + i] = e[i]
    A[A_J] = j
    _log_step(A, V, LT, LU, LA, LQ, LQD, t, q, um, has_um, n)
    _finish(A, V, t, q, OUT, R_U * n, n)
    return 0
