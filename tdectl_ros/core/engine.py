"""
The engines that run a law's scalar kernel for a controller: storage, calls, results.

A :class:`~tdectl_ros.core.controller.KernelController` packs its law's
parameters once (:attr:`~tdectl_ros.core.laws.spec.Kernel.pack`), keeps the
state in one flat vector and hands each step to an engine from here: one
robot or a batch, on the ``python`` backend (CPython over lists) or the
``numba`` one (compiled, over float64 arrays).  Both call the same kernels,
so they give the same numbers; :meth:`Engine.converted` builds the engine of
the other backend from this one's data (a controller switches at a period
boundary, see :meth:`~tdectl_ros.core.controller.KernelController.switch_backend`).

Results: every step returns a fresh :class:`StepResult` whose arrays are
views into one buffer allocated for that step alone, so a caller may keep a
result (or its ``u``) as long as it likes; a later step never writes into
it.  ``diagnostics`` is a read-only mapping over the same buffer.
"""

from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterator, Mapping, Optional, Tuple

import numpy as np

from . import kernels as K
from ._arrays import as_vector
from .backend import numba_kernels, numba_law, numba_step, python_kernels
from .errors import TimingError
from .reference import Reference
from .saturation import TorqueLimits
from .. import wire

__all__ = ['Diagnostics', 'Engine', 'PlantEngine', 'StepResult', 'make_engine',
           'make_plant_engine', 'limits_vector']

_F64 = np.dtype(np.float64)
_ROW = {name: K.ROW[name] for name in wire.KERNEL_SIGNALS}
_SIGNALS = frozenset(wire.DIAGNOSTIC_SIGNALS)


@dataclass(frozen=True)
class StepResult:
    """
    Output of one control step.

    Attributes
    ----------
    tau_cmd:
        Commanded torque before saturation, N m.
    u:
        Applied torque ``clip(tau_cmd, lower, upper)``, N m; the only value
        that may be sent to an actuator.
    saturated:
        Boolean mask, true where ``tau_cmd`` lies outside the limits.
    diagnostics:
        The :data:`~tdectl_ros.wire.DIAGNOSTIC_SIGNALS`, each shaped like ``u``
        (a mapping; NaN for a signal the law does not have).

    The arrays of one result belong to it: no later step writes into them,
    so a caller may keep a result or its ``u`` as long as it likes.

    """

    tau_cmd: np.ndarray
    u: np.ndarray
    saturated: np.ndarray
    diagnostics: Mapping[str, np.ndarray]


class Diagnostics(Mapping[str, np.ndarray]):
    """
    Read-only mapping ``signal -> (..., n) array`` over a step's output buffer.

    ``extra`` (see :meth:`with_signals`) holds signals that take the place of
    the buffer's rows: a law composed over another law's step adds its own
    without copying the others.
    """

    __slots__ = ('_rows', '_extra')

    def __init__(self, rows: np.ndarray, extra: Optional[Dict[str, np.ndarray]] = None):
        self._rows = rows
        self._extra = extra

    def with_signals(self, extra: Dict[str, np.ndarray]) -> 'Diagnostics':
        """
        Return these diagnostics with the signals of ``extra`` in place of their own.

        Nothing is copied or computed for the other signals.  Every key must be
        one of :data:`~tdectl_ros.wire.DIAGNOSTIC_SIGNALS`.
        """
        if not extra.keys() <= _SIGNALS:
            raise KeyError(f'not diagnostic signals: {sorted(set(extra) - _SIGNALS)}')
        merged = extra if self._extra is None else {**self._extra, **extra}
        return Diagnostics(self._rows, merged)

    def __getitem__(self, key: str) -> np.ndarray:
        """Return the signal ``key`` (a view into the step's own buffer; NaN if not computed)."""
        extra = self._extra
        if extra is not None:
            value = extra.get(key)
            if value is not None:
                return value
        rows = self._rows
        row = _ROW.get(key)
        if row is None:
            if key not in wire.DIAGNOSTIC_SIGNALS:
                raise KeyError(key)
            return np.full(rows.shape[:-2] + rows.shape[-1:], np.nan)
        return rows[row] if rows.ndim == 2 else rows[:, row]

    def __iter__(self) -> Iterator[str]:
        """Iterate over :data:`~tdectl_ros.wire.DIAGNOSTIC_SIGNALS`."""
        return iter(wire.DIAGNOSTIC_SIGNALS)

    def __len__(self) -> int:
        """Return the number of signals."""
        return len(wire.DIAGNOSTIC_SIGNALS)

    def __repr__(self) -> str:
        """Show the signals as a dict would."""
        return repr(dict(self))


def with_signals(diagnostics: Mapping[str, np.ndarray], extra: Dict[str, np.ndarray]
                 ) -> Mapping[str, np.ndarray]:
    """
    Return ``diagnostics`` with the signals of ``extra`` in place of theirs.

    :meth:`Diagnostics.with_signals` (nothing copied) for a kernel step's
    diagnostics; a merged dict for any other mapping.
    """
    if isinstance(diagnostics, Diagnostics):
        return diagnostics.with_signals(extra)       # nothing copied
    merged = dict(diagnostics)
    merged.update(extra)
    return merged


def _result(rows: np.ndarray, sat: np.ndarray, _new: Callable[..., Any] = object.__new__
            ) -> StepResult:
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
    return res  # type: ignore[no-any-return]


def limits_vector(limits: TorqueLimits) -> np.ndarray:
    """Return the plant limits ``(lo, hi, safe)`` per joint."""
    return np.stack([limits.lower_array, limits.upper_array, limits.safe_torque()],
                    -1).ravel().astype(float)


def _f64(x: Any) -> np.ndarray:
    """Return ``x`` as a float64 ndarray, without a copy when it already is one."""
    if type(x) is np.ndarray and x.dtype is _F64:
        return x
    return np.asarray(x, dtype=float)


def interval_error(t: float, t_last: float, period: float) -> TimingError:
    """Return the error of a sample that is not newer than the last one."""
    dt = t - t_last
    if abs(dt - period) <= 1e-9:
        dt = period
    return TimingError(f'sample time {t!r} s: expected a time after the previous sample '
                       f'(interval {dt!r} s); a repeated sample must not be stepped')


class Engine:
    """
    Runs one law's kernel for one controller (base of the four engines).

    ``step_fn`` is the law's step (a Python function; the numba engines
    compile it), ``P`` and ``MP`` the packed parameter and model vectors,
    ``shape`` ``(n,)`` or ``(B, n)``.
    """

    backend = ''
    #: The law's step as this engine calls it (the function, or numba's compiled one).
    law: Any = None

    def __init__(self, step_fn: Callable[..., int], P: np.ndarray, MP: np.ndarray,
                 shape: Tuple[int, ...], period: float, reference: Optional[Reference]):
        self.step_fn = step_fn
        self.shape = shape
        self.n = shape[-1]
        self.period = period
        self.S: Any = None
        self.R: Any = None
        self.reference: Optional[Reference] = None
        self.store(P, MP)
        self.set_reference(reference)

    # -- storage ------------------------------------------------------------------------
    def _vec(self, arr: np.ndarray) -> Any:
        raise NotImplementedError

    def store(self, P: np.ndarray, MP: np.ndarray) -> None:
        """Take new packed parameter and model vectors."""
        self._P = np.asarray(P, dtype=float)
        self._MP = np.asarray(MP, dtype=float)
        self.P = self._vec(self._P)
        self.MP = self._vec(self._MP)

    def set_reference(self, reference: Optional[Reference]) -> None:
        """Pack a new reference (``None``, or one without a kernel: evaluated by numpy)."""
        self.reference = reference
        ref = None if reference is None else reference.kernel_vector()
        self.R = None if ref is None else self._vec(ref)

    def load_state(self, S: Optional[np.ndarray]) -> None:
        """Load a flat state ``shape[:-1] + (size,)`` (``None`` clears it)."""
        self.S = None if S is None else self._vec(np.asarray(S, dtype=float))

    def state_vector(self) -> Optional[np.ndarray]:
        """Return a copy of the flat state (``None`` before a reset)."""
        return None if self.S is None else np.array(self.S, dtype=float)

    def converted(self, backend: str) -> 'Engine':
        """Return an engine of ``backend`` with this one's parameters, reference and state."""
        engine = make_engine(self.step_fn, self._P, self._MP, self.shape, self.period,
                             self.reference, backend)
        engine.load_state(self.state_vector())
        return engine

    # -- steps --------------------------------------------------------------------------
    def _require_state(self) -> None:
        if self.S is None:
            raise RuntimeError('controller.step() called before reset()')

    def _time_of_state(self) -> float:
        return float(np.asarray(self.S, dtype=float).reshape(-1, np.shape(self.S)[-1])[0, 0])

    def _fail(self, code: int, t: float, q: Any, qd: Any, u_meas: Any) -> None:
        """Raise the error the reference implementation raises for ``code``."""
        batch = len(self.shape) == 2
        n = self.n
        if code == K.ERR_Q:
            as_vector(q, n, 'q', allow_batch=batch)
        elif code == K.ERR_QD:
            as_vector(qd, n, 'qd', allow_batch=batch)
        elif code == K.ERR_UMEAS:
            as_vector(u_meas, n, 'u_meas', allow_batch=batch)
        elif code == K.ERR_INTERVAL:
            raise interval_error(t, self._time_of_state(), self.period)
        raise RuntimeError(f'kernel status {code}: expected an error above')  # pragma: no cover

    def _inputs(self, q: Any, qd: Any, u_meas: Any) -> Tuple[Any, Any, Any]:
        """
        Return the inputs as float64 arrays of the controller's shape (``None`` stays).

        Arrays of the right type and shape pass through (their finiteness is
        checked by the kernel, in the reference's order); anything else goes
        through the validation, which raises its first error in the order q,
        qd, u_meas.
        """
        shape = self.shape
        if (type(q) is np.ndarray and q.dtype is _F64 and q.shape == shape
                and (qd is None or (type(qd) is np.ndarray and qd.dtype is _F64
                                    and qd.shape == shape))
                and (u_meas is None or (type(u_meas) is np.ndarray and u_meas.dtype is _F64
                                        and u_meas.shape == shape))):
            return q, qd, u_meas
        n = self.n
        batch = len(shape) == 2
        return (as_vector(q, n, 'q', allow_batch=batch),
                None if qd is None else as_vector(qd, n, 'qd', allow_batch=batch),
                None if u_meas is None else as_vector(u_meas, n, 'u_meas', allow_batch=batch))

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """Check the inputs, evaluate the reference at ``t``, then one kernel step."""
        self._require_state()
        if self.reference is None:
            raise RuntimeError('controller has no reference; use step_arrays()')
        n = self.n
        batch = len(self.shape) == 2
        q = as_vector(q, n, 'q', allow_batch=batch)
        qd = None if qd is None else as_vector(qd, n, 'qd', allow_batch=batch)
        u_meas = None if u_meas is None else as_vector(u_meas, n, 'u_meas', allow_batch=batch)
        yd, yd_dot, yd_ddot = self.reference.evaluate(float(t))
        return self.step_arrays(float(t), q, qd, yd, yd_dot, yd_ddot, u_meas)

    def step_arrays(self, t: float, q: Any, qd: Any, yd: Any, yd_dot: Any, yd_ddot: Any,
                    u_meas: Any = None) -> StepResult:
        """Unchecked step with the reference given (``Controller.step_arrays``)."""
        raise NotImplementedError


class _OnPython(Engine):
    """The data as lists and the law's step as it is (CPython runs the kernels)."""

    backend = 'python'

    def __init__(self, *args: Any):
        self.k = python_kernels()
        super().__init__(*args)
        self.law = self.step_fn

    def _vec(self, arr: np.ndarray) -> Any:
        return np.asarray(arr, dtype=float).tolist()


class _OnNumba(Engine):
    """The data as contiguous float64 arrays and the law's step compiled."""

    backend = 'numba'
    group = ''

    def __init__(self, *args: Any):
        self.k = numba_kernels(self.group)
        super().__init__(*args)
        self.law = numba_law(self.step_fn)

    def _vec(self, arr: np.ndarray) -> Any:
        return np.ascontiguousarray(arr, dtype=float)


class _PythonEngine(_OnPython):
    """A single robot on the kernels run by CPython (lists of floats)."""

    def __init__(self, *args: Any):
        super().__init__(*args)
        self.W = [0.0] * K.wsize(self.n)
        self.OUT = [0.0] * (K.NROWS * self.n)
        self.SAT = [False] * self.n

    def _out(self) -> StepResult:
        return _result(np.array(self.OUT).reshape(K.NROWS, self.n), np.array(self.SAT))

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """Step with validated inputs and the reference evaluated (``Controller.step``)."""
        if self.S is None:          # _require_state(), written out on this per-step path
            self._require_state()
        if self.R is None:
            return super().step(t, q, qd, u_meas)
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

    def step_arrays(self, t: float, q: Any, qd: Any, yd: Any, yd_dot: Any, yd_ddot: Any,
                    u_meas: Any = None) -> StepResult:
        """Unchecked step with the reference given (``Controller.step_arrays``)."""
        self._require_state()
        ql = np.asarray(q, dtype=float).tolist()
        qdl = ql if qd is None else np.asarray(qd, dtype=float).tolist()
        uml = ql if u_meas is None else np.asarray(u_meas, dtype=float).tolist()
        t = float(t)
        code = self.law(self.P, self.MP, self.S, t, ql, qdl, qd is not None,
                        np.asarray(yd, dtype=float).tolist(),
                        np.asarray(yd_dot, dtype=float).tolist(),
                        np.asarray(yd_ddot, dtype=float).tolist(), 0, uml,
                        u_meas is not None, self.n, self.OUT, 0, self.SAT, 0, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return self._out()


class _NumbaEngine(_OnNumba):
    """A single robot on the compiled kernels."""

    group = 'step'

    def __init__(self, *args: Any):
        super().__init__(*args)
        self.W = np.zeros(K.wsize(self.n))
        self.olen = K.NROWS * self.n
        self.bound = numba_step(self.step_fn)

    def step(self, t: float, q: Any, qd: Any = None, u_meas: Any = None) -> StepResult:
        """Step with validated inputs and the reference evaluated (``Controller.step``)."""
        self._require_state()
        if self.R is None:
            return super().step(t, q, qd, u_meas)
        qa, qd, u_meas = self._inputs(q, qd, u_meas)
        n = self.n
        out = np.empty(self.olen)
        sat = np.empty(n, dtype=np.bool_)
        t = float(t)
        code = self.bound(self.P, self.MP, self.S, self.R, t, qa, qa if qd is None else qd,
                          0 if qd is None else 1, qa if u_meas is None else u_meas,
                          0 if u_meas is None else 1, n, out, sat, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(out.reshape(K.NROWS, n), sat)

    def call(self, entry: Any, t: float, q: Any, qd: Any, u_meas: Any, more_rows: int,
             *more: Any) -> Tuple[np.ndarray, np.ndarray]:
        """
        Run a compiled entry of :meth:`step`'s convention with ``more`` arguments after ``W``.

        For a composed law's fused step (law ``anticipating``): the inputs are
        converted and checked as in :meth:`step`, the output has
        ``NROWS + more_rows`` rows; returns them ``(rows, n)`` and the
        saturation flags (an error status raises as :meth:`step`'s).
        """
        self._require_state()
        qa, qd, u_meas = self._inputs(q, qd, u_meas)
        n = self.n
        out = np.empty(self.olen + more_rows * n)
        sat = np.empty(n, dtype=np.bool_)
        code = entry(self.P, self.MP, self.S, self.R, t, qa, qa if qd is None else qd,
                     0 if qd is None else 1, qa if u_meas is None else u_meas,
                     0 if u_meas is None else 1, n, out, sat, self.W, *more)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return out.reshape(-1, n), sat

    def step_arrays(self, t: float, q: Any, qd: Any, yd: Any, yd_dot: Any, yd_ddot: Any,
                    u_meas: Any = None) -> StepResult:
        """Unchecked step with the reference given (``Controller.step_arrays``)."""
        self._require_state()
        qa = _f64(q)
        n = self.n
        out = np.empty(self.olen)
        sat = np.empty(n, dtype=np.bool_)
        t = float(t)
        code = self.law(self.P, self.MP, self.S, t, qa, qa if qd is None else _f64(qd),
                        0 if qd is None else 1, _f64(yd), _f64(yd_dot), _f64(yd_ddot), 0,
                        qa if u_meas is None else _f64(u_meas), 0 if u_meas is None else 1, n,
                        out, 0, sat, 0, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(out.reshape(K.NROWS, n), sat)


def _batch_rows(engine: Engine, x: Any) -> np.ndarray:
    return np.broadcast_to(np.asarray(x, dtype=float), engine.shape)


class _PythonBatchEngine(_OnPython):
    """A batch of ``B`` robots on the kernels run by CPython (one list per member)."""

    def __init__(self, *args: Any):
        super().__init__(*args)
        self.nb = self.shape[0]
        self.W = [[0.0] * K.wsize(self.n) for _ in range(self.nb)]

    def _rows(self, x: Any) -> np.ndarray:
        return _batch_rows(self, x)

    def step_arrays(self, t: float, q: Any, qd: Any, yd: Any, yd_dot: Any, yd_ddot: Any,
                    u_meas: Any = None) -> StepResult:
        """One period of every member."""
        self._require_state()
        n, nb = self.n, self.nb
        ql = self._rows(q).tolist()
        out = [0.0] * (nb * K.NROWS * n)
        sat = [False] * (nb * n)
        t = float(t)
        qdl = ql if qd is None else self._rows(qd).tolist()
        code = self.k.batch_step(
            self.law, self.P, self.MP, self.S, t, ql, qdl, qd is not None,
            np.ravel(self._rows(yd)).tolist(), np.ravel(self._rows(yd_dot)).tolist(),
            np.ravel(self._rows(yd_ddot)).tolist(),
            ql if u_meas is None else self._rows(u_meas).tolist(), u_meas is not None, n, nb,
            out, sat, self.W)
        if code:
            self._fail(code, t, q, qd, u_meas)
        return _result(np.array(out).reshape(nb, K.NROWS, n), np.array(sat).reshape(nb, n))


class _NumbaBatchEngine(_OnNumba):
    """A batch of ``B`` robots on the compiled kernels (arrays ``(B, n)``)."""

    group = 'batch_step'

    def __init__(self, *args: Any):
        super().__init__(*args)
        self.nb = self.shape[0]
        self.W = np.zeros((self.nb, K.wsize(self.n)))

    def _rows(self, x: Any) -> np.ndarray:
        return _batch_rows(self, x)

    def step_arrays(self, t: float, q: Any, qd: Any, yd: Any, yd_dot: Any, yd_ddot: Any,
                    u_meas: Any = None) -> StepResult:
        """One period of every member."""
        self._require_state()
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


def make_engine(step_fn: Callable[..., int], P: np.ndarray, MP: np.ndarray,
                shape: Tuple[int, ...], period: float, reference: Optional[Reference],
                backend: str) -> Engine:
    """Return the engine of ``backend`` (``'python'`` or ``'numba'``) for one robot or a batch."""
    batch = len(shape) == 2
    cls: Any
    if backend == 'numba':
        cls = _NumbaBatchEngine if batch else _NumbaEngine
    elif backend == 'python':
        cls = _PythonBatchEngine if batch else _PythonEngine
    else:  # pragma: no cover - resolved by the caller
        raise ValueError(f'engine backend: expected python or numba, got {backend!r}')
    return cls(step_fn, P, MP, shape, period, reference)  # type: ignore[no-any-return]


# ------------------------------------------------------------------------------- the plant
class PlantEngine:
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


def make_plant_engine(plant: Any, backend: str) -> Tuple[str, Optional[PlantEngine]]:
    """
    Return ``(backend, engine or None)`` for a single-robot ``plant``.

    ``None`` (backend ``'numpy'``) when ``backend`` is ``'numpy'`` or the model
    or the disturbance has no kernel vector: the plant then integrates with
    numpy.
    """
    from .backend import resolve_backend
    MP = plant.model.kernel_vector()
    D = plant.disturbance.kernel_vector()
    ok = MP is not None and D is not None and plant.limits.n_joints == plant.model.n_joints
    if backend == 'numpy' or not ok:
        return 'numpy', None
    resolved = resolve_backend(backend)
    return resolved, PlantEngine(plant, MP, D, resolved)
