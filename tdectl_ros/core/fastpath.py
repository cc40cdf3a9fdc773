"""
The fast path: the numpy objects' parameters and state packed for the scalar kernels.

A :class:`~tdectl_ros.core.controllers.base.Controller` or a
:class:`~tdectl_ros.core.simulate.Plant` built with the ``python`` or
``numba`` backend (:mod:`tdectl_ros.core.backend`) hands its steps to an
engine from here.  The engine packs the parameters once (derived constants
are taken from the numpy object, so both paths start from identical
numbers), keeps the state in one flat vector and runs the kernels of
:mod:`tdectl_ros.core.kernels`.

:data:`LAW_KERNELS` is the one place that says which law has a kernel: a
dict from the law name to its :class:`LawKernel`.

Results: every step returns a fresh :class:`StepResult` whose arrays are
views into one buffer allocated for that step alone, so a caller may keep
a result (or its ``u``) as long as it likes; a later step never writes into
it.  ``diagnostics`` is a read-only mapping over the same buffer.
"""

from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterator, Mapping, Optional, Tuple

import numpy as np

from . import kernels as K
from ._arrays import as_vector
from .backend import numba_kernels, python_kernels, resolve_backend
from .controllers.base import Controller, DIAGNOSTIC_SIGNALS, StepResult
from .controllers.baselines import (ClassicTDC, ModelBackstepping, ModelBacksteppingState,
                                    PDController, PDState, TDCState)
from .controllers.proposed import BacksteppingState, BacksteppingTDE
from .controllers.tde import check_interval, sample_interval, TDEState
from .model import RobotModel, TwoLinkArm
from .reference import (ConstantReference, Disturbance, NoDisturbance, Reference,
                        SinusoidReference, SinusoidSumDisturbance, StepReference)
from .saturation import TorqueLimits

__all__ = ['LAW_KERNELS', 'COMPOSED_LAWS', 'KERNEL_SIGNALS', 'LawKernel', 'Diagnostics',
           'make_law_engine', 'make_plant_engine',
           'reference_vector', 'disturbance_vector', 'model_vector', 'model_rows',
           'limits_vector']

_F64 = np.dtype(np.float64)
#: The signals the kernels compute, one output row each, in DIAGNOSTIC_SIGNALS order;
#: the signals after them belong to other laws and read as NaN.
KERNEL_SIGNALS = DIAGNOSTIC_SIGNALS[:K.NROWS - K.R_YD]
_ROW = {name: K.R_YD + i for i, name in enumerate(KERNEL_SIGNALS)}
_UPREV = {'applied': 0.0, 'commanded': 1.0, 'measured': 2.0}


class Diagnostics(Mapping):
    """Read-only mapping ``signal -> (..., n) array`` over a step's output buffer."""

    __slots__ = ('_rows',)

    def __init__(self, rows: np.ndarray):
        self._rows = rows

    def __getitem__(self, key: str) -> np.ndarray:
        """Return the signal ``key`` (a view into the step's own buffer; NaN if not computed)."""
        rows = self._rows
        row = _ROW.get(key)
        if row is None:
            if key not in DIAGNOSTIC_SIGNALS:
                raise KeyError(key)
            return np.full(rows.shape[:-2] + rows.shape[-1:], np.nan)
        return rows[row] if rows.ndim == 2 else rows[:, row]

    def __iter__(self) -> Iterator[str]:
        """Iterate over :data:`DIAGNOSTIC_SIGNALS`."""
        return iter(DIAGNOSTIC_SIGNALS)

    def __len__(self) -> int:
        """Return the number of signals."""
        return len(DIAGNOSTIC_SIGNALS)

    def __repr__(self) -> str:
        """Show the signals as a dict would."""
        return repr(dict(self))


def _result(rows: np.ndarray, sat: np.ndarray, _new: Callable = object.__new__) -> StepResult:
    """
    Build a :class:`StepResult` over ``rows`` (``(NROWS, n)`` or ``(B, NROWS, n)``).

    Nothing is copied.  The fields are stored directly, skipping the frozen
    dataclass's ``__init__`` (one ``object.__setattr__`` per field, half the
    cost of a fast step's Python overhead); the object is the same frozen
    :class:`StepResult` afterwards.
    """
    res = _new(StepResult)
    fields_ = res.__dict__
    if rows.ndim == 2:
        fields_['tau_cmd'] = rows[K.R_TAU]
        fields_['u'] = rows[K.R_U]
    else:
        fields_['tau_cmd'] = rows[:, K.R_TAU]
        fields_['u'] = rows[:, K.R_U]
    fields_['saturated'] = sat
    fields_['diagnostics'] = Diagnostics(rows)
    return res


# -- packing ------------------------------------------------------------------------------
def _blank(pre: Tuple[int, ...], n: int) -> np.ndarray:
    return np.zeros(pre + (K.HDR + K.PW * n,))


def _put(P: np.ndarray, n: int, field: int, value: Any) -> None:
    """Write a per-joint field (any shape broadcastable to ``(..., n)``)."""
    v = np.broadcast_to(np.asarray(value, dtype=float), P.shape[:-1] + (n,))
    for i in range(n):
        P[..., K.HDR + K.PW * i + field] = v[..., i]


def _head(P: np.ndarray, field: int, value: Any) -> None:
    """Write a header field (a scalar, or one value per batch member)."""
    v = np.asarray(value, dtype=float)
    if v.ndim and v.shape[-1] == 1 and v.ndim == P.ndim:
        v = v[..., 0]
    P[..., field] = np.broadcast_to(v, P.shape[:-1])


def _put_limits(P: np.ndarray, n: int, limits: TorqueLimits) -> None:
    _put(P, n, K.J_LO, limits.lower_array)
    _put(P, n, K.J_HI, limits.upper_array)
    _put(P, n, K.J_SAFE, limits.safe_torque())


def limits_vector(limits: TorqueLimits) -> np.ndarray:
    """Return the plant limits ``(lo, hi, safe)`` per joint."""
    return np.stack([limits.lower_array, limits.upper_array, limits.safe_torque()],
                    -1).ravel().astype(float)


def _friction_code(mode: str) -> float:
    return float(('position', 'velocity', 'none').index(mode))


def model_rows(model: Optional[RobotModel], nb: Optional[int]) -> Optional[np.ndarray]:
    """
    Return the kernel vector of ``model``: ``(MODEL_LEN,)``, or ``(nb, MODEL_LEN)``.

    A :class:`TwoLinkArm` may carry per-member parameters (arrays ``(nb,)``)
    when ``nb`` is given.  ``None`` when the model has no kernel (another
    :class:`RobotModel` subclass).
    """
    from .omni import PhantomOmni
    pre = () if nb is None else (nb,)
    out = np.zeros(pre + (K.MODEL_LEN,))
    if type(model) is TwoLinkArm:
        values = [np.asarray(getattr(model, f), dtype=float)
                  for f in ('m1', 'm2', 'r1', 'r2', 'g', 'friction_coeff')]
        if nb is None and any(v.ndim for v in values):
            return None
        out[..., 0] = K.MODEL_TWO_LINK
        out[..., K.TL_GRAV] = 0.0 if model.gravity_mode == 'corrected' else 1.0
        out[..., K.TL_FRIC] = _friction_code(model.friction_mode)
        for field, v in zip((K.TL_M1, K.TL_M2, K.TL_R1, K.TL_R2, K.TL_G, K.TL_C), values):
            out[..., field] = np.broadcast_to(v, pre)
        return out
    if type(model) is PhantomOmni:
        out[..., 0] = K.MODEL_OMNI
        out[..., K.OM_FRIC] = _friction_code(model.friction_mode)
        out[..., K.OM_C] = model.friction_coeff
        out[..., K.OM_A0:K.OM_A0 + 8] = model._c
        out[..., K.OM_NACT] = len(model.active)
        out[..., K.OM_ACT:K.OM_ACT + len(model.active)] = model.active
        out[..., K.OM_LOCK:K.OM_LOCK + 3] = model.locked
        return out
    return None


def model_vector(model: Optional[RobotModel]) -> Optional[np.ndarray]:
    """Return the kernel vector of a single-robot ``model`` (``None``: no kernel)."""
    return model_rows(model, None)


def reference_vector(ref: Optional[Reference]) -> Optional[np.ndarray]:
    """Return the kernel vector of ``ref`` (``None``: no kernel for this reference)."""
    if type(ref) is SinusoidReference:
        cols = ref._arrs  # type: ignore[attr-defined]
        kind, step_time = K.REF_SINUSOID, 0.0
    elif type(ref) is ConstantReference:
        v = ref._v  # type: ignore[attr-defined]
        cols = [v, 0.0 * v, 0.0 * v, 0.0 * v]
        kind, step_time = K.REF_CONSTANT, 0.0
    elif type(ref) is StepReference:
        a, h = ref._a, ref._h  # type: ignore[attr-defined]
        cols = [a, h, 0.0 * a, 0.0 * a]
        kind, step_time = K.REF_STEP, float(ref.step_time)
    else:
        return None
    n = len(cols[0])
    out = np.zeros(K.REF_HDR + K.REF_W * n)
    out[0] = kind
    out[1] = step_time
    out[K.REF_HDR:] = np.stack(cols, -1).ravel()
    return out


def disturbance_vector(dist: Optional[Disturbance]) -> Optional[np.ndarray]:
    """Return the kernel vector of ``dist`` (``None``: no kernel for this disturbance)."""
    if type(dist) is NoDisturbance:
        return np.array([float(K.DIST_NONE), 0.0, 0.0])
    if type(dist) is SinusoidSumDisturbance:
        amp, w, ph = dist._amp, dist._w, dist._ph  # type: ignore[attr-defined]
        bias = dist._bias  # type: ignore[attr-defined]
        n, width = amp.shape
        blocks = np.concatenate([bias[:, None], np.stack([amp, w, ph], -1).reshape(n, -1)], 1)
        return np.concatenate([[float(K.DIST_SINSUM), float(dist.scale), float(width)],
                               blocks.ravel()])
    return None


# -- the laws -----------------------------------------------------------------------------
def _header_tde(P: np.ndarray, ctrl: Controller, p: Any, filt: Any) -> None:
    _head(P, K.H_L, ctrl.period)
    _head(P, K.H_VEL, float(p.velocity_source == 'measured'))
    _head(P, K.H_UPREV, _UPREV[p.u_prev_source])
    _head(P, K.H_FILT, float(filt is not None))
    _put(P, ctrl.n_joints, K.J_FILT, 0.0 if filt is None else filt)


def _no_model(pre: Tuple[int, ...]) -> np.ndarray:
    return np.zeros(pre + (K.MODEL_LEN,))


def _pack_backstepping(ctrl: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    p, c, n = ctrl.params, ctrl._d, ctrl.n_joints
    pre = ctrl._shape[:-1]
    P = _blank(pre, n)
    _header_tde(P, ctrl, p, c.filt)
    _head(P, K.H_MINV2, c.minv2)
    _head(P, K.H_OBS, float(p.observer))
    _head(P, K.H_AUX, float(('off', 'no_norm_term', 'full').index(p.aux_system)))
    _head(P, K.H_ADAPT, float(p.adaptive))
    _head(P, K.H_COMP, float(('none', 'paper', 'derived').index(p.compensation)))
    _head(P, K.H_EXACT, float(p.integration == 'exact'))
    _put_limits(P, n, ctrl.limits)
    for field, value in ((K.J_MBAR, p.mbar), (K.J_K1, p.k1), (K.J_K2, p.k2), (K.J_P1, p.p1),
                         (K.J_P2, p.p2), (K.J_J, p.j), (K.J_SIGMA, p.sigma),
                         (K.J_INV_MBAR, c.inv_mbar), (K.J_EXP_J, c.exp_j),
                         (K.J_EXP_P1, c.exp_p1), (K.J_GAIN_P1, c.gain_p1),
                         (K.J_P2_MBAR, c.p2_mbar), (K.J_THETA_GAIN, c.theta_gain),
                         (K.J_THETA_LEAK, c.theta_leak), (K.J_COMP_GAIN, c.comp_gain),
                         (K.J_EXP_A0, np.exp(-c.p2_mbar * ctrl.period))):
        _put(P, n, field, value)
    return P, _no_model(pre)


def _pack_tdc(ctrl: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    p, n = ctrl.params, ctrl.n_joints
    pre = ctrl._shape[:-1]
    P = _blank(pre, n)
    _header_tde(P, ctrl, p, ctrl._filt)
    _put_limits(P, n, ctrl.limits)
    for field, value in ((K.J_MBAR, p.mbar), (K.J_KP, p.kp), (K.J_KD, p.kd)):
        _put(P, n, field, value)
    return P, _no_model(pre)


def _controller_model(ctrl: Any, needed: bool) -> Optional[np.ndarray]:
    pre = ctrl._shape[:-1]
    if not needed:
        return _no_model(pre)
    return model_rows(ctrl.model, pre[0] if pre else None)


def _pack_pd(ctrl: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    p, n = ctrl.params, ctrl.n_joints
    grav = bool(p.gravity_compensation and ctrl.model is not None)
    MP = _controller_model(ctrl, grav)
    if MP is None:
        return None
    P = _blank(ctrl._shape[:-1], n)
    _head(P, K.H_L, ctrl.period)
    _head(P, K.H_VEL, float(p.velocity_source == 'measured'))
    _head(P, K.H_GRAV, float(grav))
    _put_limits(P, n, ctrl.limits)
    _put(P, n, K.J_KP, p.kp)
    _put(P, n, K.J_KD, p.kd)
    return P, MP


def _pack_model_backstepping(ctrl: Any) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    p, n = ctrl.params, ctrl.n_joints
    MP = _controller_model(ctrl, True)
    if MP is None:
        return None
    P = _blank(ctrl._shape[:-1], n)
    _head(P, K.H_L, ctrl.period)
    _head(P, K.H_VEL, float(p.velocity_source == 'measured'))
    _put_limits(P, n, ctrl.limits)
    for field, value in ((K.J_K1, p.k1), (K.J_K2, p.k2), (K.J_P1, p.p1), (K.J_P2, p.p2),
                         (K.J_SIGMA, p.sigma), (K.J_GAMMA, p.gamma), (K.J_BETA, p.beta),
                         (K.J_EXP_P1, np.exp(-p.p1 * ctrl.period))):
        _put(P, n, field, value)
    return P, MP


def _state_blank(t: float, t_2: float, pre: Tuple[int, ...], n: int) -> np.ndarray:
    S = np.zeros(pre + (K.SHDR + K.SW * n,))
    S[..., K.S_T] = t
    S[..., K.S_T2] = t_2
    return S


def _put_state(S: np.ndarray, n: int, field: int, value: np.ndarray) -> None:
    v = np.broadcast_to(value, S.shape[:-1] + (n,))
    for i in range(n):
        S[..., K.SHDR + K.SW * i + field] = v[..., i]


def _get_state(S: np.ndarray, n: int, field: int) -> np.ndarray:
    return np.stack([S[..., K.SHDR + K.SW * i + field] for i in range(n)], -1)


def _first(S: np.ndarray, field: int) -> float:
    return float(S.reshape(-1, S.shape[-1])[0, field])


def _tde_to_flat(tde: TDEState, pre: Tuple[int, ...], n: int) -> np.ndarray:
    S = _state_blank(tde.t, tde.t_2, pre, n)
    for field, value in ((K.S_Q1, tde.q_1), (K.S_Q2, tde.q_2), (K.S_UPREV, tde.u_prev),
                         (K.S_ACCF, tde.acc_f), (K.S_UF, tde.u_f)):
        _put_state(S, n, field, value)
    return S


def _tde_from_flat(S: np.ndarray, n: int) -> TDEState:
    return TDEState(_first(S, K.S_T), _first(S, K.S_T2), _get_state(S, n, K.S_Q1),
                    _get_state(S, n, K.S_Q2), _get_state(S, n, K.S_UPREV),
                    _get_state(S, n, K.S_ACCF), _get_state(S, n, K.S_UF))


def _bs_to_flat(state: BacksteppingState, pre: Tuple[int, ...], n: int) -> np.ndarray:
    S = _tde_to_flat(state.tde, pre, n)
    for field, value in ((K.S_Z, state.z), (K.S_LAM1, state.lambda1),
                         (K.S_LAM2, state.lambda2), (K.S_THETA, state.theta)):
        _put_state(S, n, field, value)
    return S


def _bs_from_flat(S: np.ndarray, n: int) -> BacksteppingState:
    return BacksteppingState(_tde_from_flat(S, n), _get_state(S, n, K.S_Z),
                             _get_state(S, n, K.S_LAM1), _get_state(S, n, K.S_LAM2),
                             _get_state(S, n, K.S_THETA))


def _tdc_to_flat(state: TDCState, pre: Tuple[int, ...], n: int) -> np.ndarray:
    return _tde_to_flat(state.tde, pre, n)


def _tdc_from_flat(S: np.ndarray, n: int) -> TDCState:
    return TDCState(_tde_from_flat(S, n))


def _pd_to_flat(state: PDState, pre: Tuple[int, ...], n: int) -> np.ndarray:
    S = _state_blank(state.t, state.t, pre, n)
    _put_state(S, n, K.S_Q1, state.q_1)
    return S


def _pd_from_flat(S: np.ndarray, n: int) -> PDState:
    return PDState(_first(S, K.S_T), _get_state(S, n, K.S_Q1))


def _mb_to_flat(state: ModelBacksteppingState, pre: Tuple[int, ...], n: int) -> np.ndarray:
    S = _state_blank(state.t, state.t, pre, n)
    for field, value in ((K.S_Q1, state.q_1), (K.S_LAM1, state.lambda1),
                         (K.S_LAM2, state.lambda2), (K.S_THETA, state.rho)):
        _put_state(S, n, field, value)
    return S


def _mb_from_flat(S: np.ndarray, n: int) -> ModelBacksteppingState:
    return ModelBacksteppingState(_first(S, K.S_T), _get_state(S, n, K.S_Q1),
                                  _get_state(S, n, K.S_LAM1), _get_state(S, n, K.S_LAM2),
                                  _get_state(S, n, K.S_THETA))


@dataclass(frozen=True)
class LawKernel:
    """
    How one law runs on the kernels.

    Attributes
    ----------
    law_id:
        The ``LAW_*`` identifier :func:`tdectl_ros.core.kernels.law_step` dispatches on.
    cls:
        The numpy reference class; only instances of exactly this class use
        the kernel (a subclass may override the step).
    pack:
        ``pack(controller) -> (P, MP)`` or ``None`` when this instance cannot
        run on the kernels (e.g. a nominal model without a kernel).
    to_flat, from_flat:
        Convert the law's state dataclass to the flat state and back.

    """

    law_id: int
    cls: type
    pack: Callable[[Any], Optional[Tuple[np.ndarray, np.ndarray]]]
    to_flat: Callable[[Any, Tuple[int, ...], int], np.ndarray]
    from_flat: Callable[[np.ndarray, int], Any]


_BACKSTEPPING = LawKernel(K.LAW_BACKSTEPPING, BacksteppingTDE, _pack_backstepping,
                          _bs_to_flat, _bs_from_flat)

#: Law name -> kernel: the single lookup of the fast path (a test requires an
#: entry for every name in ``core.laws.LAW_NAMES`` and a law for every entry).
LAW_KERNELS: Dict[str, LawKernel] = {
    'proposed': _BACKSTEPPING,
    'tde_backstepping': _BACKSTEPPING,
    'aux_backstepping': _BACKSTEPPING,
    'tdc': LawKernel(K.LAW_TDC, ClassicTDC, _pack_tdc, _tdc_to_flat, _tdc_from_flat),
    'pd': LawKernel(K.LAW_PD, PDController, _pack_pd, _pd_to_flat, _pd_from_flat),
    'model_backstepping': LawKernel(K.LAW_MODEL_BACKSTEPPING, ModelBackstepping,
                                    _pack_model_backstepping, _mb_to_flat, _mb_from_flat),
}


#: Laws without a kernel of their own whose steps run on another law's kernel:
#: ``anticipating`` plans a reference (numpy) and steps its ``proposed`` tracker,
#: built with the same backend.
COMPOSED_LAWS: Dict[str, str] = {'anticipating': 'proposed'}


def _kernel_for(ctrl: Controller) -> Optional[LawKernel]:
    spec = LAW_KERNELS.get(type(ctrl).name)
    if spec is None or type(ctrl) is not spec.cls:
        return None
    return spec


# -- engines ------------------------------------------------------------------------------
class _LawEngine:
    """Common part of the engines: packing, state conversion, error reporting."""

    backend = ''

    def __init__(self, ctrl: Controller, spec: LawKernel, packed: Tuple[np.ndarray, np.ndarray]):
        self.ctrl = ctrl
        self.spec = spec
        self.law = spec.law_id
        self.n = ctrl.n_joints
        self.shape = ctrl._shape
        self._store(*packed)
        self.S: Any = None
        self.R: Any = None
        self.set_reference(ctrl.reference)

    def set_reference(self, reference: Optional[Reference]) -> None:
        """Pack a new reference (``None``, or one without a kernel: evaluated by numpy)."""
        ref = reference_vector(reference)
        self.R = None if ref is None else self._vec(ref)

    def _vec(self, arr: np.ndarray) -> Any:
        raise NotImplementedError

    def _store(self, P: np.ndarray, MP: np.ndarray) -> None:
        self.P = self._vec(P)
        self.MP = self._vec(MP)

    def repack(self) -> bool:
        """Re-read the controller's parameters; False when they cannot run on the kernels."""
        packed = self.spec.pack(self.ctrl)
        if packed is None:
            return False
        self._store(*packed)
        return True

    def set_state(self, state: Any) -> None:
        """Load a state dataclass (``None`` clears it)."""
        if state is None:
            self.S = None
            return
        self.S = self._vec(self.spec.to_flat(state, self.shape[:-1], self.n))

    def get_state(self) -> Any:
        """Return a fresh state dataclass (``None`` before ``reset``)."""
        if self.S is None:
            return None
        return self.spec.from_flat(np.array(self.S, dtype=float), self.n)

    def _fail(self, code: int, t: float, q: Any, qd: Any, u_meas: Any) -> None:
        """Raise the error the reference implementation raises for ``code``."""
        n = self.n
        if code == K.ERR_Q:
            as_vector(q, n, 'q')
        elif code == K.ERR_QD:
            as_vector(qd, n, 'qd')
        elif code == K.ERR_UMEAS:
            as_vector(u_meas, n, 'u_meas')
        elif code == K.ERR_INTERVAL:
            check_interval(sample_interval(t - float(self.S[K.S_T]), self.ctrl.period), t)
        raise RuntimeError(f'kernel status {code}: expected an error above')  # pragma: no cover

    def _inputs(self, q: Any, qd: Any, u_meas: Any) -> Tuple[Any, Any, Any]:
        """
        Return the inputs as float64 ``(n,)`` arrays (``None`` stays ``None``).

        Arrays of the right type and shape pass through (their finiteness is
        checked by the kernel, in the reference's order); anything else goes
        through the reference validation, which raises its first error in
        the order q, qd, u_meas.
        """
        shape = self.shape
        if (type(q) is np.ndarray and q.dtype is _F64 and q.shape == shape
                and (qd is None or (type(qd) is np.ndarray and qd.dtype is _F64
                                    and qd.shape == shape))
                and (u_meas is None or (type(u_meas) is np.ndarray and u_meas.dtype is _F64
                                        and u_meas.shape == shape))):
            return q, qd, u_meas
        n = self.n
        return (as_vector(q, n, 'q'), None if qd is None else as_vector(qd, n, 'qd'),
                None if u_meas is None else as_vector(u_meas, n, 'u_meas'))

    def _reference_step(self, t: Any, q: Any, qd: Any, u_meas: Any) -> StepResult:
        """Validate with numpy and evaluate a reference that has no kernel."""
        assert self.ctrl.reference is not None
        n = self.n
        q = as_vector(q, n, 'q')
        qd = None if qd is None else as_vector(qd, n, 'qd')
        u_meas = None if u_meas is None else as_vector(u_meas, n, 'u_meas')
        yd, yd_dot, yd_ddot = self.ctrl.reference.evaluate(float(t))
        return self.step_arrays(float(t), q, qd, yd, yd_dot, yd_ddot, u_meas)

    def step_arrays(self, t, q, qd, yd, yd_dot, yd_ddot, u_meas=None) -> StepResult:
        raise NotImplementedError


class _PythonEngine(_LawEngine):
    """A single robot on the kernels run by CPython (lists of floats)."""

    backend = 'python'

    def __init__(self, ctrl, spec, packed):
        self.k = python_kernels()
        super().__init__(ctrl, spec, packed)
        self.W = [0.0] * K.wsize(self.n)
        self.OUT = [0.0] * (K.NROWS * self.n)
        self.SAT = [False] * self.n

    def _vec(self, arr):
        return np.asarray(arr, dtype=float).tolist()

    def _out(self) -> StepResult:
        return _result(np.array(self.OUT).reshape(K.NROWS, self.n), np.array(self.SAT))

    def step(self, t, q, qd=None, u_meas=None) -> StepResult:
        """Step with validated inputs and the reference evaluated (``Controller.step``)."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        if self.R is None:
            if self.ctrl.reference is None:
                raise RuntimeError('controller has no reference; use step_arrays()')
            return self._reference_step(t, q, qd, u_meas)
        q, qd, u_meas = self._inputs(q, qd, u_meas)
        ql = q.tolist()
        qdl = ql if qd is None else qd.tolist()
        uml = ql if u_meas is None else u_meas.tolist()
        t = float(t)
        code = self.k.checked_step(self.law, self.P, self.MP, self.S, self.R, t, ql, qdl,
                                   qd is not None, uml, u_meas is not None, self.n, self.OUT,
                                   self.SAT, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return self._out()

    def step_arrays(self, t, q, qd, yd, yd_dot, yd_ddot, u_meas=None) -> StepResult:
        """Unchecked step with the reference given (``Controller.step_arrays``)."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        ql = np.asarray(q, dtype=float).tolist()
        qdl = ql if qd is None else np.asarray(qd, dtype=float).tolist()
        uml = ql if u_meas is None else np.asarray(u_meas, dtype=float).tolist()
        t = float(t)
        code = self.k.law_step(self.law, self.P, self.MP, self.S, t, ql, qdl, qd is not None,
                               np.asarray(yd, dtype=float).tolist(),
                               np.asarray(yd_dot, dtype=float).tolist(),
                               np.asarray(yd_ddot, dtype=float).tolist(), 0, uml,
                               u_meas is not None, self.n, self.OUT, 0, self.SAT, 0, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return self._out()


def _f64(x: Any) -> np.ndarray:
    """Return ``x`` as a float64 ndarray, without a copy when it already is one."""
    if type(x) is np.ndarray and x.dtype is _F64:
        return x
    return np.asarray(x, dtype=float)


class _NumbaEngine(_LawEngine):
    """A single robot on the compiled kernels."""

    backend = 'numba'

    def __init__(self, ctrl, spec, packed):
        self.k = numba_kernels('step')
        super().__init__(ctrl, spec, packed)
        self.W = np.zeros(K.wsize(self.n))
        self.olen = K.NROWS * self.n

    def _vec(self, arr):
        return np.ascontiguousarray(arr, dtype=float)

    def step(self, t, q, qd=None, u_meas=None) -> StepResult:
        """Step with validated inputs and the reference evaluated (``Controller.step``)."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        if self.R is None:
            if self.ctrl.reference is None:
                raise RuntimeError('controller has no reference; use step_arrays()')
            return self._reference_step(t, q, qd, u_meas)
        qa, qd, u_meas = self._inputs(q, qd, u_meas)
        qda = qa if qd is None else qd
        uma = qa if u_meas is None else u_meas
        n = self.n
        out = np.empty(self.olen)
        sat = np.empty(n, dtype=np.bool_)
        t = float(t)
        code = self.k.checked_step(self.law, self.P, self.MP, self.S, self.R, t, qa, qda,
                                   0 if qd is None else 1, uma, 0 if u_meas is None else 1, n,
                                   out, sat, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(out.reshape(K.NROWS, n), sat)

    def step_arrays(self, t, q, qd, yd, yd_dot, yd_ddot, u_meas=None) -> StepResult:
        """Unchecked step with the reference given (``Controller.step_arrays``)."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        qa = _f64(q)
        n = self.n
        out = np.empty(self.olen)
        sat = np.empty(n, dtype=np.bool_)
        t = float(t)
        code = self.k.law_step(self.law, self.P, self.MP, self.S, t, qa,
                               qa if qd is None else _f64(qd), 0 if qd is None else 1,
                               _f64(yd), _f64(yd_dot), _f64(yd_ddot), 0,
                               qa if u_meas is None else _f64(u_meas),
                               0 if u_meas is None else 1, n,
                               out, 0, sat, 0, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(out.reshape(K.NROWS, n), sat)


class _NumbaBatchEngine(_LawEngine):
    """A batch of ``B`` robots on the compiled kernels (arrays ``(B, n)``)."""

    backend = 'numba'

    def __init__(self, ctrl, spec, packed):
        self.k = numba_kernels('batch_step')
        super().__init__(ctrl, spec, packed)
        self.nb = ctrl._shape[0]
        self.W = np.zeros((self.nb, K.wsize(self.n)))

    def _vec(self, arr):
        return np.ascontiguousarray(arr, dtype=float)

    def _rows(self, x: Any) -> np.ndarray:
        return np.broadcast_to(np.asarray(x, dtype=float), self.shape)

    def step(self, t, q, qd=None, u_meas=None) -> StepResult:
        """Validate with numpy, evaluate the reference, then :meth:`step_arrays`."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        if self.ctrl.reference is None:
            raise RuntimeError('controller has no reference; use step_arrays()')
        n = self.n
        q = as_vector(q, n, 'q', allow_batch=True)
        qd = None if qd is None else as_vector(qd, n, 'qd', allow_batch=True)
        u_meas = None if u_meas is None else as_vector(u_meas, n, 'u_meas', allow_batch=True)
        yd, yd_dot, yd_ddot = self.ctrl.reference.evaluate(float(t))
        return self.step_arrays(float(t), q, qd, yd, yd_dot, yd_ddot, u_meas)

    def step_arrays(self, t, q, qd, yd, yd_dot, yd_ddot, u_meas=None) -> StepResult:
        """One period of every member."""
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')
        qa = self._rows(q)
        n, nb = self.n, self.nb
        out = np.empty(nb * K.NROWS * n)
        sat = np.empty(nb * n, dtype=np.bool_)
        t = float(t)
        code = self.k.batch_step(self.law, self.P, self.MP, self.S, t, qa,
                                 qa if qd is None else self._rows(qd), 0 if qd is None else 1,
                                 np.ravel(self._rows(yd)), np.ravel(self._rows(yd_dot)),
                                 np.ravel(self._rows(yd_ddot)),
                                 qa if u_meas is None else self._rows(u_meas),
                                 0 if u_meas is None else 1, n, nb, out, sat, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(out.reshape(nb, K.NROWS, n), sat.reshape(nb, n))

    def _fail(self, code, t, q, qd, u_meas):
        check_interval(sample_interval(t - float(self.S[0, K.S_T]), self.ctrl.period), t)
        raise RuntimeError(f'kernel status {code}')  # pragma: no cover


def make_law_engine(ctrl: Controller, backend: str) -> Tuple[str, Optional[_LawEngine]]:
    """
    Return ``(resolved backend, engine or None)`` for ``ctrl``.

    ``None`` (backend ``'numpy'``) when the numpy reference serves it: asked
    for, or the law, its nominal model or (for ``python``) a batch has no kernel.
    """
    spec = _kernel_for(ctrl)
    packed = None if spec is None else spec.pack(ctrl)
    batch = ctrl.batch is not None
    resolved = resolve_backend(backend, batch=batch, has_kernel=packed is not None)
    if resolved == 'numpy' or spec is None or packed is None:
        return 'numpy', None
    if resolved == 'python':
        return resolved, _PythonEngine(ctrl, spec, packed)
    if batch:
        return resolved, _NumbaBatchEngine(ctrl, spec, packed)
    return resolved, _NumbaEngine(ctrl, spec, packed)


# -- the plant ----------------------------------------------------------------------------
class _PlantEngine:
    """``Plant.step`` of a single robot on the kernels."""

    def __init__(self, plant: Any, MP: np.ndarray, D: np.ndarray, backend: str):
        self.backend = backend
        self.n = plant.model.n_joints
        self.period = plant.period
        self.substeps = plant.substeps
        self.numba = backend == 'numba'
        lim = limits_vector(plant.limits)
        self.k: Any
        self.MP: Any
        self.LIM: Any
        self.D: Any
        self.W: Any
        if self.numba:
            self.k = numba_kernels('plant')
            self.MP, self.LIM, self.D = (np.ascontiguousarray(v) for v in (MP, lim, D))
            self.W = np.zeros(K.wsize(self.n))
        else:
            self.k = python_kernels()
            self.MP, self.LIM, self.D = MP.tolist(), lim.tolist(), D.tolist()
            self.W = [0.0] * K.wsize(self.n)

    def step(self, t: float, q: Any, qd: Any, u: Any) -> Tuple[np.ndarray, np.ndarray]:
        """Advance one period; returns fresh arrays ``(q, qd)``."""
        n = self.n
        if self.numba:
            qo = np.empty(n)
            qdo = np.empty(n)
            self.k.plant_step(self.MP, self.LIM, self.D, float(t), self.period, self.substeps,
                              _f64(q), _f64(qd), _f64(u), n, self.W, qo, qdo)
            return qo, qdo
        ql = np.asarray(q, dtype=float).tolist()
        qdl = np.asarray(qd, dtype=float).tolist()
        self.k.plant_step(self.MP, self.LIM, self.D, float(t), self.period, self.substeps, ql,
                          qdl, np.asarray(u, dtype=float).tolist(), n, self.W, ql, qdl)
        return np.array(ql), np.array(qdl)


def make_plant_engine(plant: Any, backend: str) -> Tuple[str, Optional[_PlantEngine]]:
    """Return ``(resolved backend, engine or None)`` for a single-robot ``plant``."""
    MP = model_vector(plant.model)
    D = disturbance_vector(plant.disturbance)
    ok = MP is not None and D is not None and plant.limits.n_joints == plant.model.n_joints
    resolved = resolve_backend(backend, has_kernel=ok)
    if resolved == 'numpy' or MP is None or D is None:
        return 'numpy', None
    return resolved, _PlantEngine(plant, MP, D, resolved)
