"""
Scalar per-step kernels every law shares: references, models, the plant, the loops.

One source, two executors.  Every function here is plain Python over
indexable containers of floats: explicit loops over joint indices, ``math``
only, no numpy call, no allocation, no object.  CPython runs them as they are
on lists (the ``python`` backend); numba compiles the very same functions for
float64 arrays (the ``numba`` backend, :mod:`tdectl_ros.core.backend`).  Each
law's own step lives in its module under :mod:`tdectl_ros.core.laws` and
follows the calling convention of :mod:`tdectl_ros.core.laws.spec`; the
entry points here (:func:`checked_step`, :func:`batch_step`,
:func:`closed_loop`, :func:`batch_loop`) take that step as their first
argument (a function: numba passes it as a first-class function, so one
compiled loop serves every law).  The numpy classes of
:mod:`tdectl_ros.core.oracle` and :mod:`tdectl_ros.core.model` are the
reference these kernels are tested against (``test/core/test_kernels.py``,
1e-12 per step).

A module whose functions may be compiled says so with ``KERNEL_MODULE =
True``; the backend compiles a law's step and every kernel function it calls,
with the module constants they read frozen in.  The on-disk cache of the
compiled code lives in a directory keyed by a hash of every kernel module's
source (:mod:`tdectl_ros.core.backend`), so a change to any of them, or to
the signal list they read from :mod:`tdectl_ros.wire`, invalidates it.

Flat layouts (``n`` joints, per-joint blocks joint-major):

* law parameters ``P`` and state ``S``: declared by each law
  (:class:`~tdectl_ros.core.laws.spec.Layout`);
* step output ``OUT``: :data:`NROWS` rows of ``n``: ``R_TAU``, ``R_U``, then
  :data:`KERNEL_SIGNALS` (NaN where a law lacks the signal); ``SAT`` the
  saturation flags;
* references ``R``, disturbances ``D``, models ``MP``, limits ``LIM``: see
  the ``REF_*``, ``DIST_*``, ``MODEL_*`` and ``LIM_*`` constants.

Status codes returned by the steps: :data:`OK`, :data:`ERR_INTERVAL` (the
sample is not newer than the previous one: nothing was changed) and, from
:func:`checked_step`, :data:`ERR_Q`, :data:`ERR_QD`, :data:`ERR_UMEAS` (a
non-finite input: nothing was changed).
"""

import math
from typing import Any, Callable, cast, Tuple

from .. import wire as _wire

#: The backend may compile the functions of this module.
KERNEL_MODULE = True

#: The type of a kernel's array argument: a float64 (or boolean) array when numba runs
#: the kernel, a list (or ``array.array``) of floats when CPython does (the ``python``
#: backend).  ``Any``: both are indexed alike, and neither executor reads annotations.
Vec = Any
#: A batch of such arrays indexed by member (``P[b]``): a 2-D array or a list of rows.
Rows = Any
#: A law's step (calling convention: :mod:`tdectl_ros.core.laws.spec`); returns a status.
LawStep = Callable[..., int]

#: Options of ``numba.njit`` for every kernel.  They live here, not in the backend,
#: because numba's cache key does not include them: a change must change this file.
#: ``error_model='numpy'``: a division by zero gives inf/NaN as in the numpy
#: reference, instead of raising.  The GIL is kept (no ``nogil``): a step is then
#: atomic for the other Python threads of a node, as the numpy step is; with the
#: GIL released, a second thread could step or reset the same controller while its
#: state and scratch arrays are being written.
JIT_OPTIONS = {'cache': True, 'error_model': 'numpy'}

# -- status codes -------------------------------------------------------------------------
OK = 0
ERR_INTERVAL = 1
ERR_Q = 2
ERR_QD = 3
ERR_UMEAS = 4

# -- step output rows: R_TAU, R_U, then the signals a kernel can write --------------------
#: The diagnostic signals a law kernel can write, one output row each, in this order
#: (:data:`tdectl_ros.wire.KERNEL_SIGNALS`); the composed laws' signals come after them.
KERNEL_SIGNALS = _wire.KERNEL_SIGNALS
R_TAU = 0
R_U = 1
ROW = {name: 2 + i for i, name in enumerate(KERNEL_SIGNALS)}
R_YD = ROW['yd']
R_YD_DOT = ROW['yd_dot']
R_ERROR = ROW['error']
R_QD_EST = ROW['qd_est']
R_ACC_EST = ROW['acc_est']
R_E1 = ROW['e1']
R_E2 = ROW['e2']
R_D_HAT = ROW['D_hat']
R_LAMBDA1 = ROW['lambda1']
R_LAMBDA2 = ROW['lambda2']
R_THETA_HAT = ROW['theta_hat']
NROWS = 2 + len(KERNEL_SIGNALS)

# -- references: [kind, step_time] then per joint (a, b, c, d) ------------------------------
REF_SINUSOID = 0      # (offset, sin amplitude, cos amplitude, omega)
REF_CONSTANT = 1      # (value, -, -, -)
REF_STEP = 2          # (initial, height, -, -)
REF_HDR = 2
REF_W = 4

# -- disturbances: [kind, scale, width] then per joint (bias, (A, w, phi) x width) ----------
DIST_NONE = 0
DIST_SINSUM = 1
DIST_HDR = 3

# -- models -------------------------------------------------------------------------------
MODEL_NONE = 0
MODEL_TWO_LINK = 1    # [kind, gravity (0 corrected, 1 as printed), friction, m1, m2, r1, r2,
#                        g, c]
MODEL_OMNI = 2        # [kind, -, friction, c, a0, a2, a3, b, m22, m33, k2, k3,
#                        n_active, active x 3, locked x 3]
FRIC_POSITION = 0
FRIC_VELOCITY = 1
FRIC_NONE = 2
_FRICTION_CODES = {'position': FRIC_POSITION, 'velocity': FRIC_VELOCITY, 'none': FRIC_NONE}
TL_GRAV = 1
TL_FRIC = 2
TL_M1 = 3
TL_M2 = 4
TL_R1 = 5
TL_R2 = 6
TL_G = 7
TL_C = 8
OM_FRIC = 2
OM_C = 3
OM_A0 = 4
OM_NACT = 12
OM_ACT = 13
OM_LOCK = 16
MODEL_LEN = 19

# -- plant limits: per joint (lo, hi, safe) -----------------------------------------------
LIM_W = 3

# -- scratch ------------------------------------------------------------------------------
#: Length of the scratch array ``W`` for ``n`` joints is ``wsize(n)``.
W_PER_JOINT = 40
W_FIXED = 96


def friction_code(mode: object) -> float:
    """Return the ``FRIC_*`` code of a friction mode (``position``, ``velocity``, ``none``)."""
    return float(_FRICTION_CODES[str(mode)])


def wsize(n: int) -> int:
    """Return the scratch length every kernel needs for ``n`` joints."""
    return W_FIXED + W_PER_JOINT * n + 4 * n * n


# =========================================================================================
# small helpers
# =========================================================================================
def sin(x: float) -> float:
    """``math.sin`` with IEEE semantics: NaN for an infinite argument (CPython raises)."""
    return math.sin(x) if -math.inf < x < math.inf else math.nan


def cos(x: float) -> float:
    """``math.cos`` with IEEE semantics: NaN for an infinite argument (CPython raises)."""
    return math.cos(x) if -math.inf < x < math.inf else math.nan


def clip1(x: float, lo: float, hi: float, safe: float) -> float:
    """Return ``min(max(x, lo), hi)``; NaN gives ``safe`` (as ``TorqueLimits.clip``)."""
    if x != x:
        return safe
    if x < lo:
        return lo
    if x > hi:
        return hi
    return x


def snap(dt: float, period: float) -> float:
    """Return ``period`` when ``dt`` is within 1 ns of it, else ``dt`` (``sample_interval``)."""
    if abs(dt - period) <= 1e-9:
        return period
    return dt


def all_finite(x: Vec, n: int) -> bool:
    """Return True when the first ``n`` entries of ``x`` are finite."""
    for i in range(n):
        if not math.isfinite(x[i]):
            return False
    return True


def solve_small(A: Vec, a0: int, b: Vec, b0: int, n: int, x: Vec, x0: int) -> None:
    """
    Solve ``A y = b`` by Gaussian elimination with partial pivoting.

    ``A`` is ``n x n`` row-major at ``A[a0:]`` (overwritten), ``b`` at
    ``b[b0:]`` (overwritten), the solution goes to ``x[x0:x0 + n]``.
    """
    for c in range(n):
        piv = c
        best = abs(A[a0 + c * n + c])
        for r in range(c + 1, n):
            v = abs(A[a0 + r * n + c])
            if v > best:
                best = v
                piv = r
        if piv != c:
            for k in range(n):
                tmp = A[a0 + c * n + k]
                A[a0 + c * n + k] = A[a0 + piv * n + k]
                A[a0 + piv * n + k] = tmp
            tmp = b[b0 + c]
            b[b0 + c] = b[b0 + piv]
            b[b0 + piv] = tmp
        d = A[a0 + c * n + c]
        for r in range(c + 1, n):
            f = A[a0 + r * n + c] / d
            if f != 0.0:
                for k in range(c + 1, n):
                    A[a0 + r * n + k] = A[a0 + r * n + k] - f * A[a0 + c * n + k]
                b[b0 + r] = b[b0 + r] - f * b[b0 + c]
    for r in range(n - 1, -1, -1):
        acc = b[b0 + r]
        for k in range(r + 1, n):
            acc = acc - A[a0 + r * n + k] * x[x0 + k]
        x[x0 + r] = acc / A[a0 + r * n + r]


# =========================================================================================
# references and disturbances
# =========================================================================================
def ref_eval(R: Vec, n: int, t: float, yd: Vec, ydd: Vec, yddd: Vec) -> None:
    """Write ``(yd, yd_dot, yd_ddot)`` at time ``t`` (as ``Reference.evaluate``)."""
    kind = R[0]
    for i in range(n):
        b = REF_HDR + REF_W * i
        if kind == REF_SINUSOID:
            off = R[b]
            a = R[b + 1]
            c = R[b + 2]
            w = R[b + 3]
            s = sin(w * t)
            co = cos(w * t)
            yd[i] = off + a * s + c * co
            ydd[i] = w * (a * co - c * s)
            yddd[i] = -w * w * (a * s + c * co)
        elif kind == REF_CONSTANT:
            yd[i] = R[b] + 0.0 * t
            ydd[i] = 0.0
            yddd[i] = 0.0
        else:
            yd[i] = R[b] + R[b + 1] * (1.0 if t >= R[1] else 0.0)
            ydd[i] = 0.0
            yddd[i] = 0.0


def dist_eval(D: Vec, n: int, t: float, out: Vec, o: int) -> None:
    """Write the disturbance torque ``d(t)`` to ``out[o:o + n]``."""
    if D[0] == DIST_NONE:
        for i in range(n):
            out[o + i] = 0.0
        return
    scale = D[1]
    width = int(D[2])
    for i in range(n):
        b = DIST_HDR + i * (1 + 3 * width)
        s = 0.0
        for k in range(width):
            term = D[b + 1 + 3 * k] * sin(D[b + 2 + 3 * k] * t + D[b + 3 + 3 * k])
            s = term if k == 0 else s + term
        out[o + i] = scale * (D[b] + s)


# =========================================================================================
# robot models
# =========================================================================================
def friction(MP: Vec, q: Vec, qd: Vec, n: int, out: Vec, o: int) -> None:
    """Friction torque ``c sin(q)``, ``c sin(qd)`` or 0 to ``out[o:o + n]``."""
    kind = MP[0]
    mode = MP[TL_FRIC] if kind == MODEL_TWO_LINK else MP[OM_FRIC]
    c = MP[TL_C] if kind == MODEL_TWO_LINK else MP[OM_C]
    for i in range(n):
        if mode == FRIC_POSITION:
            out[o + i] = c * sin(q[i])
        elif mode == FRIC_VELOCITY:
            out[o + i] = c * sin(qd[i])
        else:
            out[o + i] = 0.0


def tl_gravity(MP: Vec, q: Vec, out: Vec, o: int) -> None:
    """Two-link gravity torque (``TwoLinkArm.gravity``)."""
    m1 = MP[TL_M1]
    m2 = MP[TL_M2]
    r1 = MP[TL_R1]
    r2 = MP[TL_R2]
    g = MP[TL_G]
    g2 = m2 * r2 * g * cos(q[0] + q[1])
    if MP[TL_GRAV] == 0.0:
        g1 = (m1 + m2) * r1 * g * cos(q[0]) + g2
    else:
        g1 = (m1 + m2) * r1 * r1 * g * cos(q[1]) + g2
    out[o] = g1
    out[o + 1] = g2


def tl_mass(MP: Vec, q: Vec, M: Vec, m0: int) -> None:
    """Two-link inertia matrix, row-major to ``M[m0:m0 + 4]``."""
    m1 = MP[TL_M1]
    m2 = MP[TL_M2]
    r1 = MP[TL_R1]
    r2 = MP[TL_R2]
    c2 = cos(q[1])
    a = m2 * r2 * r2
    b = m2 * r1 * r2 * c2
    m12 = a + b
    M[m0] = (m1 + m2) * r1 * r1 + a + 2.0 * b
    M[m0 + 1] = m12
    M[m0 + 2] = m12
    M[m0 + 3] = a + 0.0 * c2


def tl_bias(MP: Vec, q: Vec, qd: Vec, out: Vec, o: int, W: Vec, w0: int) -> None:
    """Two-link ``C qd + G + F`` (``TwoLinkArm.bias``); scratch ``W[w0:w0 + 4]``."""
    h = MP[TL_M2] * MP[TL_R1] * MP[TL_R2] * sin(q[1])
    c1 = -h * qd[1] * (2.0 * qd[0] + qd[1])
    c2 = h * qd[0] * qd[0]
    tl_gravity(MP, q, W, w0)
    friction(MP, q, qd, 2, W, w0 + 2)
    out[o] = c1 + W[w0] + W[w0 + 2]
    out[o + 1] = c2 + W[w0 + 1] + W[w0 + 3]


def tl_forward(MP: Vec, q: Vec, qd: Vec, u: Vec, u0: int, d: Vec, d0: int, out: Vec, o: int,
               W: Vec, w0: int) -> None:
    """Two-link joint acceleration by Cramer's rule (``TwoLinkArm.forward_dynamics``)."""
    m1 = MP[TL_M1]
    m2 = MP[TL_M2]
    r1 = MP[TL_R1]
    r2 = MP[TL_R2]
    g = MP[TL_G]
    q1 = q[0]
    q2 = q[1]
    v1 = qd[0]
    v2 = qd[1]
    s2 = sin(q2)
    c2 = cos(q2)
    a = m2 * r2 * r2
    k = m2 * r1 * r2
    b = k * c2
    h = k * s2
    m11 = (m1 + m2) * r1 * r1 + a + 2.0 * b
    m12 = a + b
    g2 = m2 * r2 * g * cos(q1 + q2)
    if MP[TL_GRAV] == 0.0:
        g1 = (m1 + m2) * r1 * g * cos(q1) + g2
    else:
        g1 = (m1 + m2) * r1 * r1 * g * c2 + g2
    friction(MP, q, qd, 2, W, w0)
    rhs0 = u[u0] - W[w0] + d[d0]
    rhs1 = u[u0 + 1] - W[w0 + 1] + d[d0 + 1]
    f1 = rhs0 + h * v2 * (2.0 * v1 + v2) - g1
    f2 = rhs1 - h * v1 * v1 - g2
    det = m11 * a - m12 * m12
    out[o] = (a * f1 - m12 * f2) / det
    out[o + 1] = (m11 * f2 - m12 * f1) / det


def om_angles(MP: Vec, q: Vec, W: Vec, w0: int) -> Tuple[float, float]:
    """Return the raw ``(theta2, theta3)`` of the Omni; full angles to ``W[w0:w0 + 3]``."""
    for k in range(3):
        W[w0 + k] = MP[OM_LOCK + k]
    na = int(MP[OM_NACT])
    for ia in range(na):
        W[w0 + int(MP[OM_ACT + ia])] = q[ia]
    th2 = W[w0 + 1]
    return th2, W[w0 + 1] + W[w0 + 2]


def om_full_mass(MP: Vec, th2: float, th3: float, M: Vec, m0: int) -> None:
    """Omni ``M_q = T^T M_theta T`` for the 3 base joints, row-major to ``M[m0:m0 + 9]``."""
    a0 = MP[OM_A0]
    a2 = MP[OM_A0 + 1]
    a3 = MP[OM_A0 + 2]
    b = MP[OM_A0 + 3]
    m11 = a0 + a2 * cos(2 * th2) + a3 * cos(2 * th3) \
        + b * cos(th2) * sin(th3)
    m23 = -0.5 * b * sin(th2 - th3)
    m22 = MP[OM_A0 + 4] + 0.0 * m11
    m33 = MP[OM_A0 + 5] + 0.0 * m11
    M[m0] = m11
    M[m0 + 1] = 0.0
    M[m0 + 2] = 0.0
    M[m0 + 3] = 0.0
    M[m0 + 4] = (m22 + m23) + (m23 + m33)
    M[m0 + 5] = m23 + m33
    M[m0 + 6] = 0.0
    M[m0 + 7] = m23 + m33
    M[m0 + 8] = m33


def om_mass(MP: Vec, q: Vec, n: int, M: Vec, m0: int, W: Vec, w0: int) -> None:
    """Omni inertia matrix of the active joints, row-major to ``M[m0:m0 + n * n]``."""
    th2, th3 = om_angles(MP, q, W, w0)
    om_full_mass(MP, th2, th3, W, w0 + 3)
    for ia in range(n):
        i = int(MP[OM_ACT + ia])
        for ja in range(n):
            M[m0 + ia * n + ja] = W[w0 + 3 + 3 * i + int(MP[OM_ACT + ja])]


def om_gravity(MP: Vec, q: Vec, n: int, out: Vec, o: int, W: Vec, w0: int) -> None:
    """Omni gravity torque of the active joints."""
    th2, th3 = om_angles(MP, q, W, w0)
    g1 = MP[OM_A0 + 6] * cos(th2)
    g2 = MP[OM_A0 + 7] * sin(th3)
    W[w0 + 3] = 0.0
    W[w0 + 4] = g1 + g2
    W[w0 + 5] = g2
    for ia in range(n):
        out[o + ia] = W[w0 + 3 + int(MP[OM_ACT + ia])]


def om_dm(i: int, j: int, k: int, s11_1: float, s23_1: float, s11_2: float, s23_2: float) -> float:
    """Return ``dM_q[i, j] / dq_k`` of the Omni (full base-joint indices)."""
    if k == 0:
        return 0.0
    s11 = s11_1 if k == 1 else s11_2
    s23 = s23_1 if k == 1 else s23_2
    if i == 0 and j == 0:
        return s11
    if i == 1 and j == 1:
        return s23 + s23
    if (i == 1 and j == 2) or (i == 2 and j == 1):
        return s23
    return 0.0


def om_bias(MP: Vec, q: Vec, qd: Vec, n: int, out: Vec, o: int, W: Vec, w0: int) -> None:
    """Omni ``C qd + G + F`` of the active joints (Christoffel symbols of ``M``)."""
    th2, th3 = om_angles(MP, q, W, w0)
    a2 = MP[OM_A0 + 1]
    a3 = MP[OM_A0 + 2]
    b = MP[OM_A0 + 3]
    d2_11 = -2 * a2 * sin(2 * th2) - b * sin(th2) * sin(th3)
    d2_23 = -0.5 * b * cos(th2 - th3)
    d3_11 = -2 * a3 * sin(2 * th3) + b * cos(th2) * cos(th3)
    d3_23 = 0.5 * b * cos(th2 - th3)
    s11_1 = d2_11 + d3_11      # d/dq_shoulder = d/dtheta2 + d/dtheta3
    s23_1 = d2_23 + d3_23
    for ia in range(n):
        i = int(MP[OM_ACT + ia])
        cq = 0.0
        for ja in range(n):
            j = int(MP[OM_ACT + ja])
            cij = 0.0
            for ka in range(n):
                k = int(MP[OM_ACT + ka])
                gam = 0.5 * (om_dm(i, j, k, s11_1, s23_1, d3_11, d3_23)
                             + om_dm(i, k, j, s11_1, s23_1, d3_11, d3_23)
                             - om_dm(j, k, i, s11_1, s23_1, d3_11, d3_23))
                cij = cij + gam * qd[ka]
            cq = cq + cij * qd[ja]
        W[w0 + 6 + ia] = cq
    om_gravity(MP, q, n, W, w0 + 9, W, w0 + 12)
    friction(MP, q, qd, n, W, w0 + 18)
    for ia in range(n):
        out[o + ia] = W[w0 + 6 + ia] + W[w0 + 9 + ia] + W[w0 + 18 + ia]


def model_mass(MP: Vec, q: Vec, n: int, M: Vec, m0: int, W: Vec, w0: int) -> None:
    """Inertia matrix of the model ``MP``, row-major to ``M[m0:m0 + n * n]``."""
    if MP[0] == MODEL_TWO_LINK:
        tl_mass(MP, q, M, m0)
    else:
        om_mass(MP, q, n, M, m0, W, w0)


def model_bias(MP: Vec, q: Vec, qd: Vec, n: int, out: Vec, o: int, W: Vec, w0: int) -> None:
    """``C qd + G + F`` of the model ``MP``."""
    if MP[0] == MODEL_TWO_LINK:
        tl_bias(MP, q, qd, out, o, W, w0)
    else:
        om_bias(MP, q, qd, n, out, o, W, w0)


def model_gravity(MP: Vec, q: Vec, n: int, out: Vec, o: int, W: Vec, w0: int) -> None:
    """Gravity torque of the model ``MP``."""
    if MP[0] == MODEL_TWO_LINK:
        tl_gravity(MP, q, out, o)
    else:
        om_gravity(MP, q, n, out, o, W, w0)


def model_forward(MP: Vec, q: Vec, qd: Vec, u: Vec, u0: int, d: Vec, d0: int, n: int, out: Vec,
                  o: int, W: Vec, w0: int) -> None:
    """Joint acceleration ``M^-1 (u + d - C qd - G - F)`` of the model ``MP``."""
    if MP[0] == MODEL_TWO_LINK:
        tl_forward(MP, q, qd, u, u0, d, d0, out, o, W, w0)
    else:
        generic_forward(MP, q, qd, u, u0, d, d0, n, out, o, W, w0)


def generic_forward(MP: Vec, q: Vec, qd: Vec, u: Vec, u0: int, d: Vec, d0: int, n: int, out: Vec,
                    o: int, W: Vec, w0: int) -> None:
    """``RobotModel.forward_dynamics``: ``rhs = u - bias + d``, then a linear solve."""
    m0 = w0
    r0 = w0 + n * n
    s0 = r0 + n
    model_bias(MP, q, qd, n, W, r0, W, s0)
    for i in range(n):
        W[r0 + i] = u[u0 + i] - W[r0 + i] + d[d0 + i]
    model_mass(MP, q, n, W, m0, W, s0)
    solve_small(W, m0, W, r0, n, out, o)


# =========================================================================================
# the plant: RK4 under a held torque
# =========================================================================================
def plant_step(MP: Vec, LIM: Vec, D: Vec, t: float, period: float, nsub: int, q: Vec, qd: Vec,
               u: Vec, n: int, W: Vec, qo: Vec, qdo: Vec) -> None:
    """
    Advance ``(q, qd)`` from ``t`` to ``t + L`` under the held torque ``u`` (``Plant.step``).

    The new state goes to ``qo``, ``qdo`` (which may be ``q``, ``qd``).  The
    two-link arm's closed form is called directly rather than through
    :func:`model_forward`: compiled, a dispatching call with array arguments
    costs more than the arm's dynamics (plant step 1.0 -> 0.66 us here).
    """
    # scratch, n each: u clipped, d at three stages, q, qd, the stages k1v..k4v and k2q..k4q,
    # the stage positions (2 n), then the dynamics' own
    wu, wd0, wdm, wd1, wq, wv = 0, n, 2 * n, 3 * n, 4 * n, 5 * n
    k1v, k2q, k2v, k3q, k3v, k4q, k4v = 6 * n, 7 * n, 8 * n, 9 * n, 10 * n, 11 * n, 12 * n
    wfree = 13 * n
    ws = wfree + 2 * n
    two_link = MP[0] == MODEL_TWO_LINK
    for i in range(n):
        W[wu + i] = clip1(u[i], LIM[LIM_W * i], LIM[LIM_W * i + 1], LIM[LIM_W * i + 2])
        W[wq + i] = q[i]
        W[wv + i] = qd[i]
    h = period / nsub
    two_s = 2 * nsub
    for s in range(nsub):
        dist_eval(D, n, t + period * ((2 * s) / two_s), W, wd0)
        dist_eval(D, n, t + period * ((2 * s + 1) / two_s), W, wdm)
        dist_eval(D, n, t + period * ((2 * s + 2) / two_s), W, wd1)
        qs = W[wq:wq + n]
        vs = W[wv:wv + n]
        if two_link:
            tl_forward(MP, qs, vs, W, wu, W, wd0, W, k1v, W, ws)
        else:
            generic_forward(MP, qs, vs, W, wu, W, wd0, n, W, k1v, W, ws)
        for i in range(n):
            W[k2q + i] = vs[i] + 0.5 * h * W[k1v + i]
            W[wfree + i] = qs[i] + 0.5 * h * vs[i]
        if two_link:
            tl_forward(MP, W[wfree:wfree + n], W[k2q:k2q + n], W, wu, W, wdm, W, k2v, W, ws)
        else:
            generic_forward(MP, W[wfree:wfree + n], W[k2q:k2q + n], W, wu, W, wdm, n, W, k2v,
                            W, ws)
        for i in range(n):
            W[k3q + i] = vs[i] + 0.5 * h * W[k2v + i]
            W[wfree + i] = qs[i] + 0.5 * h * W[k2q + i]
        if two_link:
            tl_forward(MP, W[wfree:wfree + n], W[k3q:k3q + n], W, wu, W, wdm, W, k3v, W, ws)
        else:
            generic_forward(MP, W[wfree:wfree + n], W[k3q:k3q + n], W, wu, W, wdm, n, W, k3v,
                            W, ws)
        for i in range(n):
            W[k4q + i] = vs[i] + h * W[k3v + i]
            W[wfree + i] = qs[i] + h * W[k3q + i]
        if two_link:
            tl_forward(MP, W[wfree:wfree + n], W[k4q:k4q + n], W, wu, W, wd1, W, k4v, W, ws)
        else:
            generic_forward(MP, W[wfree:wfree + n], W[k4q:k4q + n], W, wu, W, wd1, n, W, k4v,
                            W, ws)
        for i in range(n):
            W[wq + i] = qs[i] + (h / 6.0) * (vs[i] + 2.0 * W[k2q + i] + 2.0 * W[k3q + i]
                                             + W[k4q + i])
            W[wv + i] = vs[i] + (h / 6.0) * (W[k1v + i] + 2.0 * W[k2v + i]
                                             + 2.0 * W[k3v + i] + W[k4v + i])
    for i in range(n):
        qo[i] = W[wq + i]
        qdo[i] = W[wv + i]


# =========================================================================================
# stepping a law
# =========================================================================================
def put_torque(OUT: Vec, o0: int, n: int, i: int, tau: float, P: Vec, b: int, SAT: Vec,
               s0: int) -> float:
    """
    Write joint ``i``'s commanded and applied torque and its saturation flag; return ``u``.

    ``P[b:]`` is the joint's parameter block, which starts with the base slots
    (``lo``, ``hi``, ``safe``: :data:`tdectl_ros.core.laws.spec.BASE_PARAMS`).
    """
    lo = P[b]
    hi = P[b + 1]
    u = clip1(tau, lo, hi, P[b + 2])
    OUT[o0 + R_TAU * n + i] = tau
    OUT[o0 + R_U * n + i] = u
    SAT[s0 + i] = tau > hi or tau < lo
    return u


def put_tracking(OUT: Vec, o0: int, n: int, i: int, y: float, y_dot: float, e: float) -> None:
    """Write joint ``i``'s reference, reference velocity and tracking error rows."""
    OUT[o0 + R_YD * n + i] = y
    OUT[o0 + R_YD_DOT * n + i] = y_dot
    OUT[o0 + R_ERROR * n + i] = e


def nan_row(OUT: Vec, o0: int, n: int, row: int) -> None:
    """Fill output row ``row`` with NaN (a signal the law does not have)."""
    nan_rows(OUT, o0, n, (row,))


def nan_rows(OUT: Vec, o0: int, n: int, rows: Tuple[int, ...]) -> None:
    """Fill the output rows ``rows`` with NaN (the signals a law does not have)."""
    for row in rows:
        for i in range(n):
            OUT[o0 + row * n + i] = math.nan


def rows_without(signals: Tuple[str, ...]) -> Tuple[int, ...]:
    """Return the output rows of the :data:`KERNEL_SIGNALS` not in ``signals`` (not a kernel)."""
    return tuple(ROW[name] for name in KERNEL_SIGNALS if name not in signals)


def input_error(q: Vec, qd: Vec, has_qd: int, um: Vec, has_um: int, n: int) -> int:
    """Return 0, or :data:`ERR_Q`, :data:`ERR_QD` or :data:`ERR_UMEAS` for a non-finite input."""
    if not all_finite(q, n):
        return ERR_Q
    if has_qd != 0 and not all_finite(qd, n):
        return ERR_QD
    if has_um != 0 and not all_finite(um, n):
        return ERR_UMEAS
    return 0


def ref_slot(n: int) -> int:
    """Return where the reference of a checked step starts in ``W`` (after the law's scratch)."""
    return W_FIXED + (W_PER_JOINT - 3) * n + 4 * n * n


def checked_step(law: LawStep, P: Vec, MP: Vec, S: Vec, R: Vec, t: float, q: Vec, qd: Vec,
                 has_qd: int, um: Vec, has_um: int, n: int, OUT: Vec, SAT: Vec, W: Vec) -> int:
    """
    Validate the inputs, evaluate the reference at ``t`` and step ``law`` (``Controller.step``).

    Returns :data:`ERR_Q`, :data:`ERR_QD` or :data:`ERR_UMEAS` for a
    non-finite input, before anything is changed.
    """
    code = input_error(q, qd, has_qd, um, has_um, n)
    if code != 0:
        return code
    wr = ref_slot(n)
    yd = W[wr:wr + n]          # views of W when compiled, copies on the python backend
    ydd = W[wr + n:wr + 2 * n]
    yddd = W[wr + 2 * n:wr + 3 * n]
    ref_eval(R, n, t, yd, ydd, yddd)
    return law(P, MP, S, t, q, qd, has_qd, yd, ydd, yddd, 0, um, has_um, n, OUT, 0, SAT, 0, W)


#: The law of a compiled copy of :func:`bound_checked_step` (set in the copy's globals;
#: ``None`` here, where nothing calls it: typed as what the copy calls).
LAW = cast(LawStep, None)


def bound_checked_step(P: Vec, MP: Vec, S: Vec, R: Vec, t: float, q: Vec, qd: Vec, has_qd: int,
                       um: Vec, has_um: int, n: int, OUT: Vec, SAT: Vec, W: Vec) -> int:
    """
    :func:`checked_step` of the law ``LAW``, bound when this entry is compiled (numba only).

    The real-time step: a law passed as an argument costs numba a lookup of its
    compiled overload on every call (~130 us); bound, the call is direct.
    """
    code = input_error(q, qd, has_qd, um, has_um, n)
    if code != 0:
        return code
    wr = ref_slot(n)
    yd = W[wr:wr + n]
    ydd = W[wr + n:wr + 2 * n]
    yddd = W[wr + 2 * n:wr + 3 * n]
    ref_eval(R, n, t, yd, ydd, yddd)
    return LAW(P, MP, S, t, q, qd, has_qd, yd, ydd, yddd, 0, um, has_um, n, OUT, 0, SAT, 0, W)


def batch_step(law: LawStep, P: Rows, MP: Rows, S: Rows, t: float, q: Rows, qd: Rows, has_qd: int,
               yd: Vec, ydd: Vec, yddd: Vec, um: Rows, has_um: int, n: int, nb: int, OUT: Vec,
               SAT: Vec, W: Rows) -> int:
    """
    Step ``nb`` members of a batch with ``law`` (rows ``P[b]``, ``S[b]``, ``q[b]``, ...).

    The reference rows are ``yd[b * n:(b + 1) * n]``; member ``b`` writes its
    output rows at ``b * NROWS * n`` and its flags at ``b * n``.  The members
    share the sample time, so an interval error stops at the first member,
    before any state changed.
    """
    for b in range(nb):
        status = law(P[b], MP[b], S[b], t, q[b], qd[b], has_qd, yd, ydd, yddd, b * n, um[b],
                     has_um, n, OUT, b * NROWS * n, SAT, b * n, W[b])
        if status != OK:
            return status
    return OK


# =========================================================================================
# offline closed loops (``simulate``, ``simulate_batch``)
# =========================================================================================
def nan_tail(out_q: Vec, out_qd: Vec, out_o: Vec, out_sat: Vec, row0: int, row1: int,
             n: int) -> None:
    """Fill the output rows ``row0 <= row < row1`` with NaN, flags false (every loop died)."""
    for row in range(row0, row1):
        for i in range(n):
            out_q[row * n + i] = math.nan
            out_qd[row * n + i] = math.nan
            out_sat[row * n + i] = False
        for r in range(NROWS):
            for i in range(n):
                out_o[row * NROWS * n + r * n + i] = math.nan


def closed_loop(law: LawStep, P: Vec, MPc: Vec, S: Vec, yd: Vec, ydd: Vec, yddd: Vec, MPp: Vec,
                LIM: Vec, D: Vec, period: float, nsub: int, measured: int, n: int, k0: int,
                k1: int, steps: int, out_q: Vec, out_qd: Vec, out_o: Vec, out_sat: Vec, W: Vec,
                qs: Vec, vs: Vec, applied: Vec) -> int:
    """
    Run steps ``k0 <= k < k1`` of one offline closed loop of ``law`` (``simulate``).

    ``qs``, ``vs`` hold the plant state at step ``k0`` and ``applied`` the
    torque the robot reports (zero at the start); all three are updated.  The
    reference rows are ``yd[k * n:(k + 1) * n]`` (and the derivatives);
    outputs per step ``k``: ``out_q``, ``out_qd`` at ``k * n``, the step output
    rows at ``k * NROWS * n``, the saturation flags at ``k * n``.  Returns
    ``k1``, or ``-(k + 1)`` when no position is finite any more after step
    ``k``: the rows after ``k`` up to ``steps`` are then NaN (flags false), as
    in ``simulate``.
    """
    wl = W_FIXED + (W_PER_JOINT - 3) * n + 4 * n * n      # the law's scratch ends here
    for k in range(k0, k1):
        t = k * period
        o0 = k * NROWS * n
        law(P, MPc, S, t, qs, vs, measured, yd, ydd, yddd, k * n, applied, 1, n, out_o, o0,
            out_sat, k * n, W)
        for i in range(n):
            out_q[k * n + i] = qs[i]
            out_qd[k * n + i] = vs[i]
            W[wl + i] = out_o[o0 + R_U * n + i]
        plant_step(MPp, LIM, D, t, period, nsub, qs, vs, W[wl:wl + n], n, W, qs, vs)
        finite = False
        for i in range(n):
            applied[i] = clip1(W[wl + i], LIM[LIM_W * i], LIM[LIM_W * i + 1],
                               LIM[LIM_W * i + 2])
            if math.isfinite(qs[i]):
                finite = True
        if not finite:
            nan_tail(out_q, out_qd, out_o, out_sat, k + 1, steps, n)
            return -(k + 1)
    return k1


def batch_loop(law: LawStep, P: Rows, MPc: Rows, S: Rows, yd: Vec, ydd: Vec, yddd: Vec, MPp: Rows,
               LIM: Vec, D: Rows, period: float, nsub: int, measured: int, n: int, nb: int,
               k0: int, k1: int, steps: int, out_q: Vec, out_qd: Vec, out_o: Vec, out_sat: Vec,
               W: Rows, qs: Rows, vs: Rows, applied: Rows) -> int:
    """
    Run steps ``k0 <= k < k1`` of ``nb`` closed loops in lock-step (``simulate_batch``).

    Member ``b`` has the rows ``P[b]``, ``MPc[b]``, ``S[b]``, ``MPp[b]``,
    ``D[b]`` and the work rows ``W[b]``, ``qs[b]``, ``vs[b]``, ``applied[b]``
    (as in :func:`closed_loop`); inputs and outputs are laid out
    ``(K, B, ...)`` flat.  Returns ``k1``, or ``-(k + 1)`` when no position of
    any member is finite after step ``k`` (NaN from there on, as in
    ``simulate_batch``).
    """
    wl = W_FIXED + (W_PER_JOINT - 3) * n + 4 * n * n
    for k in range(k0, k1):
        t = k * period
        finite = False
        for b in range(nb):
            row = k * nb + b
            o0 = row * NROWS * n
            Wb = W[b]
            qb = qs[b]
            vb = vs[b]
            ab = applied[b]
            law(P[b], MPc[b], S[b], t, qb, vb, measured, yd, ydd, yddd, row * n, ab, 1, n,
                out_o, o0, out_sat, row * n, Wb)
            for i in range(n):
                out_q[row * n + i] = qb[i]
                out_qd[row * n + i] = vb[i]
                Wb[wl + i] = out_o[o0 + R_U * n + i]
            plant_step(MPp[b], LIM, D[b], t, period, nsub, qb, vb, Wb[wl:wl + n], n, Wb, qb, vb)
            for i in range(n):
                ab[i] = clip1(Wb[wl + i], LIM[LIM_W * i], LIM[LIM_W * i + 1],
                              LIM[LIM_W * i + 2])
                if math.isfinite(qb[i]):
                    finite = True
        if not finite:
            nan_tail(out_q, out_qd, out_o, out_sat, (k + 1) * nb, steps * nb, n)
            return -(k + 1)
    return k1
