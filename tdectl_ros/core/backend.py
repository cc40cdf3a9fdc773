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

Compilation happens once per process and group of entry points
(:data:`GROUPS`: a controller needs ``step``, a plant ``plant``, ...), in
:func:`numba_kernels`, when the first numba-backed object that needs the
group is built (or in :func:`warm_up`, which a node calls at configure time
and which returns the seconds it took), never inside a control period:
every entry point is compiled eagerly for its explicit signature, so a call
with other types fails instead of compiling.

The compiled code is cached on disk (numba's ``cache=True``).  That cache is
valid by construction: numba (>= 0.68, the version the ``fast`` extra
requires) keys every entry by the SHA-256 of the source file's content, the
numba version, the function's bytecode, its signature and the CPU, and
:mod:`tdectl_ros.core.kernels` holds every compiled function, every
constant they read (it imports only :mod:`math`) and the compiler options
(:data:`~tdectl_ros.core.kernels.JIT_OPTIONS`; numba's key does not include
options, so they must not live anywhere else), so any change to the
compiled code changes that file and invalidates the cache.
"""

import functools
import os
import time
import types
from typing import Any, Dict, Optional, Sequence, Tuple

from . import kernels as _k
from .errors import ConfigError

__all__ = ['BACKENDS', 'GROUPS', 'numba_module', 'numba_kernels', 'python_kernels',
           'resolve_backend', 'warm_up', 'INSTALL_HINT']

BACKENDS = ('auto', 'numba', 'python', 'numpy')

#: The one line printed when numba is requested but missing.
INSTALL_HINT = 'numba is not installed: pip install "tdectl_ros[fast]"'

#: Kernels compiled lazily (typed from their callers) and cached.
_HELPERS = (
    'sin', 'cos', 'clip1', 'snap', 'all_finite', 'solve_small', 'ref_eval', 'dist_eval',
    'friction', 'tl_gravity', 'tl_mass', 'tl_bias', 'tl_forward', 'om_angles', 'om_full_mass',
    'om_mass', 'om_gravity', 'om_dm', 'om_bias', 'model_mass', 'model_bias', 'model_gravity',
    'generic_forward', 'model_forward', 'nan_rows', 'tde_front', 'tde_advance', 'bs_step',
    'tdc_step', 'pd_step', 'mb_step',
)

#: Entry points compiled together, for one kind of user: a controller (``step``),
#: a batch controller, a plant, ``simulate``, ``simulate_batch``.
GROUPS: Dict[str, Tuple[str, ...]] = {
    'step': ('law_step', 'checked_step'),
    'batch_step': ('batch_step',),
    'plant': ('plant_step',),
    'simulate': ('closed_loop',),
    'batch': ('batch_loop',),
}
_DEPENDS: Dict[str, Tuple[str, ...]] = {
    'batch_step': ('step',), 'simulate': ('step', 'plant'), 'batch': ('step', 'plant')}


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


def _jit(numba: types.ModuleType, ns: Dict[str, Any], name: str, signature: Any) -> Any:
    """Wrap kernel ``name`` with numba in ``ns`` (callees resolve from ``ns``)."""
    src = getattr(_k, name)
    fn = types.FunctionType(src.__code__, ns, name, src.__defaults__, src.__closure__)
    fn.__doc__ = src.__doc__
    jit = numba.njit(**_k.JIT_OPTIONS) if signature is None \
        else numba.njit(signature, **_k.JIT_OPTIONS)
    ns[name] = jit(fn)
    return ns[name]


def _signatures() -> Dict[str, Any]:
    """Return the explicit signature of every entry point."""
    from numba import boolean, float64, int64, types as nt, void
    f1 = float64[:]
    f2 = float64[:, :]
    b1 = boolean[:]
    r1 = nt.Array(float64, 1, 'A', readonly=True)       # inputs a caller may pass read-only
    r2 = nt.Array(float64, 2, 'A', readonly=True)
    i = int64
    return {
        'law_step': i(i, f1, f1, f1, float64, r1, r1, i, r1, r1, r1, i, r1, i, i, f1, i, b1, i,
                      f1),
        'checked_step': i(i, f1, f1, f1, f1, float64, r1, r1, i, r1, i, i, f1, b1, f1),
        'batch_step': i(i, f2, f2, f2, float64, r2, r2, i, r1, r1, r1, r2, i, i, i, f1, b1, f2),
        'plant_step': void(f1, f1, f1, float64, float64, i, r1, r1, r1, i, f1, f1, f1),
        'closed_loop': i(i, f1, f1, f1, r1, r1, r1, f1, f1, f1, float64, i, i, i, i, i, i, f1,
                         f1, f1, b1, f1, f1, f1, f1),
        'batch_loop': i(i, f2, f2, f2, r1, r1, r1, f2, f1, f2, float64, i, i, i, i, i, i, i, f1,
                        f1, f1, b1, f2, f2, f2, f2),
    }


@functools.lru_cache(maxsize=None)
def _namespace() -> Dict[str, Any]:
    """Return the kernels' namespace with every helper wrapped by numba (typed lazily)."""
    numba = numba_module()
    if numba is None:
        raise ConfigError(INSTALL_HINT)
    ns = dict(vars(_k))
    for name in _HELPERS:
        _jit(numba, ns, name, None)
    return ns


@functools.lru_cache(maxsize=None)
def _compiled(group: str) -> Tuple[float, Dict[str, Any]]:
    """Compile (or load) the entry points of ``group``; return (seconds, dispatchers)."""
    seconds = sum(_compiled(dep)[0] for dep in _DEPENDS.get(group, ()))
    ns = _namespace()
    numba = numba_module()
    assert numba is not None              # _namespace() raised otherwise
    signatures = _signatures()
    t0 = time.perf_counter()
    entries = {name: _jit(numba, ns, name, signatures[name]) for name in GROUPS[group]}
    return seconds + time.perf_counter() - t0, entries


def numba_kernels(*groups: str) -> types.SimpleNamespace:
    """
    Compile (or load from numba's cache) the kernels of ``groups``, once per process.

    ``groups`` are keys of :data:`GROUPS` (default: all).  Returns a namespace
    with the compiled entry points of those groups (``checked_step``,
    ``law_step``, ``batch_step``, ``plant_step``, ``closed_loop``,
    ``batch_loop``), ``compile_seconds`` (the time their first compilation
    or cache load took in this process) and ``helpers``: the lower-level
    kernels (compiled for the types of their first call; for tests).

    Raises
    ------
    ConfigError
        When numba is missing (message: :data:`INSTALL_HINT`).

    """
    entries: Dict[str, Any] = {}
    seconds = 0.0
    for group in groups or tuple(GROUPS):
        spent, compiled = _compiled(group)
        seconds += spent
        entries.update(compiled)
    ns = _namespace()
    helpers = types.SimpleNamespace(**{name: ns[name] for name in _HELPERS})
    return types.SimpleNamespace(**entries, helpers=helpers, compile_seconds=seconds)


def warm_up(backend: str = 'auto', groups: Sequence[str] = ()) -> float:
    """
    Prepare ``backend`` before any control loop starts; return the seconds it took.

    For numba this compiles the kernels of ``groups`` (default: all of
    :data:`GROUPS`) or loads them from the cache, once per process;
    ``auto`` without numba, ``python`` and ``numpy`` need nothing (0.0 is
    returned).  Building a numba-backed controller or plant compiles what it
    needs at construction; calling this at configure time makes the cost
    explicit.  Afterwards no step compiles anything.
    """
    resolved = resolve_backend(backend)
    if resolved != 'numba':
        return 0.0
    t0 = time.perf_counter()
    numba_kernels(*groups)
    return time.perf_counter() - t0
