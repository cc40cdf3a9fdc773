"""
Execution backends of the control core: which implementation runs a step.

* ``'numpy'``: the reference implementation (array code in
  :mod:`tdectl_ros.core.controllers`, :mod:`tdectl_ros.core.model`), serving a
  single robot ``(n,)`` and a batch ``(B, n)`` alike;
* ``'python'``: the scalar kernels of :mod:`tdectl_ros.core.kernels` run by
  CPython on lists (always available, single robot only);
* ``'numba'``: the same kernels compiled by numba (``pip install
  "tdectl_ros[fast]"``), single robot and batch;
* ``'auto'`` (default): ``numba`` when it can be imported, else ``python``
  for a single robot and ``numpy`` for a batch; ``numpy`` for a law, model or
  reference without a kernel.

Setting the environment variable ``TDECTL_NUMBA=0`` makes ``auto`` ignore an
installed numba (the pure-Python fallback then runs).

Compilation happens once per process, in :func:`numba_kernels`, the first
time a numba-backed object is built (or in :func:`warm_up`, which a node
calls at configure time and which returns the seconds it took), never inside
a control period: every entry point is compiled eagerly for its explicit
signature, so a call with other types fails instead of compiling.

The compiled code is cached on disk (numba's ``cache=True``).  That cache is
valid by construction: numba (>= 0.68, the version the ``fast`` extra
requires) keys every entry by the SHA-256 of the source file's content, the
numba version, the function's bytecode and the CPU, and
:mod:`tdectl_ros.core.kernels` holds every compiled function and every
constant they read (it imports only :mod:`math`), so any change to the
compiled code changes that file and invalidates the cache.
"""

import functools
import os
import time
import types
from typing import Any, Optional

from . import kernels as _k
from .errors import ConfigError

__all__ = ['BACKENDS', 'numba_module', 'numba_kernels', 'python_kernels', 'resolve_backend',
           'warm_up', 'INSTALL_HINT']

BACKENDS = ('auto', 'numba', 'python', 'numpy')

#: The one line printed when numba is requested but missing.
INSTALL_HINT = 'numba is not installed: pip install "tdectl_ros[fast]"'

#: Kernels compiled lazily (typed from their callers) and cached.
_HELPERS = (
    'clip1', 'snap', 'all_finite', 'solve_small', 'ref_eval', 'dist_eval', 'friction',
    'tl_gravity', 'tl_mass', 'tl_bias', 'tl_forward', 'om_angles', 'om_full_mass', 'om_mass',
    'om_gravity', 'om_dm', 'om_bias', 'model_mass', 'model_bias', 'model_gravity',
    'model_forward', 'nan_rows', 'tde_front', 'tde_advance', 'bs_step', 'tdc_step', 'pd_step',
    'mb_step',
)


def numba_module() -> Optional[types.ModuleType]:
    """Return the numba module, or ``None`` when it is missing or disabled (``TDECTL_NUMBA=0``)."""
    if os.environ.get('TDECTL_NUMBA', '1').strip().lower() in ('0', 'false', 'no', 'off'):
        return None
    try:
        import numba
    except ImportError:
        return None
    return numba


def resolve_backend(requested: str, *, batch: bool = False, has_kernel: bool = True) -> str:
    """
    Return the backend that serves a request.

    Parameters
    ----------
    requested:
        One of :data:`BACKENDS`.
    batch:
        True for a batch of closed loops (``python`` does not serve batches).
    has_kernel:
        False when the law, model or reference has no scalar kernel
        (only ``numpy`` can serve it).

    Raises
    ------
    ConfigError
        For an unknown name, ``numba`` without numba, or a backend that
        cannot serve the request.

    """
    if requested not in BACKENDS:
        raise ConfigError(f'backend: expected one of {BACKENDS}, got {requested!r}')
    if requested == 'auto':
        if not has_kernel:
            return 'numpy'
        if numba_module() is not None:
            return 'numba'
        return 'numpy' if batch else 'python'
    if requested == 'numpy':
        return 'numpy'
    if not has_kernel:
        raise ConfigError(f'backend: {requested!r} needs a scalar kernel for this law, model '
                          "and reference; use 'numpy' or 'auto'")
    if requested == 'python' and batch:
        raise ConfigError("backend: 'python' runs a single robot; use 'numba' or 'numpy' "
                          'for a batch')
    if requested == 'numba' and numba_module() is None:
        raise ConfigError(INSTALL_HINT)
    return requested


def python_kernels() -> types.ModuleType:
    """Return the kernels as plain Python functions (the ``python`` backend)."""
    return _k


@functools.lru_cache(maxsize=None)
def numba_kernels() -> types.SimpleNamespace:
    """
    Compile (or load from numba's cache) the kernels, once per process.

    Returns a namespace with the compiled entry points ``checked_step``,
    ``law_step``, ``batch_step``, ``plant_step``, ``closed_loop`` and
    ``batch_loop``, ``compile_seconds``, and ``helpers``: the lower-level
    kernels (compiled for the types of their first call; for tests).

    Raises
    ------
    ConfigError
        When numba is missing (message: :data:`INSTALL_HINT`).

    """
    numba = numba_module()
    if numba is None:
        raise ConfigError(INSTALL_HINT)
    from numba import boolean, float64, int64, types as nt
    f1 = float64[:]
    f2 = float64[:, :]
    b1 = boolean[:]
    r1 = nt.Array(float64, 1, 'A', readonly=True)       # inputs a caller may pass read-only
    r2 = nt.Array(float64, 2, 'A', readonly=True)
    t0 = time.perf_counter()
    # Copies of the kernels in a namespace where each callee name is its compiled
    # version: numba resolves the calls at compile time from this namespace.
    ns = dict(vars(_k))

    def jit(name: str, signature: Any = None):
        src = getattr(_k, name)
        fn = types.FunctionType(src.__code__, ns, name, src.__defaults__, src.__closure__)
        fn.__doc__ = src.__doc__
        opts = {'cache': True, 'nogil': True}
        ns[name] = numba.njit(signature, **opts)(fn) if signature is not None \
            else numba.njit(**opts)(fn)
        return ns[name]

    helpers = types.SimpleNamespace(**{name: jit(name) for name in _HELPERS})
    i = int64
    law = jit('law_step', i(i, f1, f1, f1, float64, r1, r1, i, r1, r1, r1, i, r1, i, i, f1, i,
                            b1, i, f1))
    checked = jit('checked_step', i(i, f1, f1, f1, f1, float64, r1, r1, i, r1, i, i, f1, b1, f1))
    plant = jit('plant_step', numba.void(f1, f1, f1, float64, float64, i, r1, r1, r1, i, f1, f1,
                                         f1))
    loop = jit('closed_loop', i(i, f1, f1, f1, r1, r1, r1, f1, f1, f1, float64, i, i, i, i, i,
                                i, f1, f1, f1, b1, f1, f1, f1, f1))
    batch_loop = jit('batch_loop', i(i, f2, f2, f2, r1, r1, r1, f2, f1, f2, float64, i, i, i, i,
                                     i, i, i, f1, f1, f1, b1, f2, f2, f2, f2))
    batch_step = jit('batch_step', i(i, f2, f2, f2, float64, r2, r2, i, r1, r1, r1, r2, i, i,
                                     i, f1, b1, f2))
    return types.SimpleNamespace(checked_step=checked, law_step=law, batch_step=batch_step,
                                 plant_step=plant, closed_loop=loop, batch_loop=batch_loop,
                                 helpers=helpers, compile_seconds=time.perf_counter() - t0)


def warm_up(backend: str = 'auto') -> float:
    """
    Prepare ``backend`` before any control loop starts; return the seconds it took.

    For numba this compiles every kernel (or loads it from the cache) in this
    process; ``auto`` without numba, ``python`` and ``numpy`` need nothing
    (0.0 is returned).  Call it at configure time: afterwards no step compiles.
    """
    resolved = resolve_backend(backend)
    if resolved != 'numba':
        return 0.0
    t0 = time.perf_counter()
    numba_kernels()
    return time.perf_counter() - t0
