"""
Execution backends of the control core: which executor runs the scalar kernels.

* ``'python'``: the scalar kernels (:mod:`tdectl_ros.core.kernels` and each
  law's step, :mod:`tdectl_ros.core.laws`) run by CPython on lists (always
  available);
* ``'numba'``: the same functions compiled by numba (``pip install
  "tdectl_ros[fast]"``);
* ``'auto'`` (default): ``numba`` when it can be imported, else ``python``.

Setting the environment variable ``TDECTL_NUMBA=0`` makes ``auto`` ignore an
installed numba.  The numpy classes of :mod:`tdectl_ros.core.oracle` are the
reference the kernels are tested against; no product path runs them.
(:class:`~tdectl_ros.core.simulate.Plant` keeps a numpy path of its own, for
robot models without a kernel.)

Compiling.  :func:`compile_kernel` compiles one kernel function and every
kernel function it calls (functions of modules that declare ``KERNEL_MODULE
= True``), each with the globals of its own module frozen in, once per
process.  The entry points (:data:`GROUPS`) have explicit signatures and
take the law's step as a first-class function, so one compiled loop serves
every law, a law's step is compiled once for its signature
(:data:`LAW_SIGNATURE`), and a call with other types fails instead of
compiling inside a control period.  :func:`numba_kernels` returns the entry
points of some groups, :func:`numba_law` a law's compiled step; a node calls
:func:`warm_up` (or :meth:`BackgroundCompile.load`) before its loop runs.

The on-disk cache.  numba keys each cached function by the content of its own
source file; a kernel also freezes in code and constants from other files
(the shared helpers, the law layouts, the signal list of
:mod:`tdectl_ros.wire`).  So the cache lives in a directory of its own
(:func:`cache_dir`) named by a hash of every source file of
``tdectl_ros/core`` and of ``wire.py`` and of the numba version: a change to any
of them starts a new cache, and a stale compiled kernel is never loaded.
"""

import functools
import hashlib
import os
from pathlib import Path
import sys
import threading
import time
import types
from typing import Any, Callable, Dict, Iterable, Optional, Sequence, Tuple

from . import kernels as _k
from .errors import ConfigError

__all__ = ['BACKENDS', 'BackgroundCompile', 'BOUND', 'GROUPS', 'INSTALL_HINT', 'cache_dir',
           'child_cwd',
           'compile_kernel', 'is_cached', 'mark_cached', 'numba_available', 'numba_bound',
           'numba_law',
           'numba_module', 'numba_kernels', 'numba_step',
           'python_kernels', 'resolve_backend', 'warm_up']

BACKENDS = ('auto', 'numba', 'python')

#: The one line printed when numba is requested but missing.
INSTALL_HINT = 'numba is not installed: pip install "tdectl_ros[fast]"'

#: Entry points compiled together, for one kind of user: a controller (``step``),
#: a batch controller, a plant, ``simulate``, ``simulate_batch``.
GROUPS: Dict[str, Tuple[str, ...]] = {
    'step': ('checked_step',),
    'batch_step': ('batch_step',),
    'plant': ('plant_step',),
    'simulate': ('closed_loop',),
    'batch': ('batch_loop',),
    # law anticipating's kernels (core/plan_kernels.py): its helpers for the numpy path
    'anticipate': ('plan_eval', 'log_step', 'finish'),
}

#: The entry of a group compiled once per law, with the law bound into it
#: (:func:`numba_bound`): the real-time step of one robot.
BOUND: Dict[str, str] = {'step': 'bound_checked_step', 'anticipate': 'bound_anticipating_step'}

_LOCK = threading.RLock()


def numba_available() -> bool:
    """Return whether numba can be imported (without importing it) and is not disabled."""
    if os.environ.get('TDECTL_NUMBA', '1').strip().lower() in ('0', 'false', 'no', 'off'):
        return False
    import importlib.util
    return importlib.util.find_spec('numba') is not None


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
        True for a batch of closed loops (kept for the callers; both backends
        serve batches).
    has_kernel:
        False when the law, model or reference cannot run on the kernels.

    Raises
    ------
    ConfigError
        For an unknown name, ``numba`` without numba, or no kernel.

    """
    if requested not in BACKENDS:
        raise ConfigError(f'backend: expected one of {BACKENDS}, got {requested!r}')
    if not has_kernel:
        raise ConfigError('backend: this law, robot model and reference have no scalar kernel')
    if requested == 'auto':
        return 'numba' if numba_module() is not None else 'python'
    if requested == 'numba' and numba_module() is None:
        raise ConfigError(INSTALL_HINT)
    return requested


def python_kernels() -> types.ModuleType:
    """Return the shared kernels as plain Python functions (the ``python`` backend)."""
    return _k


# --------------------------------------------------------------------------- the cache
def child_cwd() -> str:
    """
    Return the directory to start a ``python -m tdectl_ros...`` child in.

    ``-m`` puts the working directory first on the child's ``sys.path``: started
    where another ``tdectl_ros`` source tree lies (a checkout, a workspace), the
    child would import that one instead of the package of its parent.  Started
    in the directory that holds this package, it imports the same.
    """
    return str(Path(__file__).resolve().parents[2])


def _source_files() -> Iterable[Path]:
    core = Path(__file__).resolve().parent
    yield from sorted(core.rglob('*.py'))
    yield core.parent / 'wire.py'


def _numba_version() -> str:
    """Return the installed numba's version without importing numba ('' when unavailable)."""
    if not numba_available():
        return ''
    from importlib import metadata
    try:
        return metadata.version('numba')
    except metadata.PackageNotFoundError:
        return ''


@functools.lru_cache(maxsize=None)
def source_hash() -> str:
    """
    Return the hash of every source that compiled kernels freeze in (and numba's version).

    numba is not imported (its import holds a running loop's thread up to ~40 ms:
    :class:`BackgroundCompile`).
    """
    h = hashlib.sha256(_numba_version().encode())
    h.update(sys.version.encode())
    for path in _source_files():
        h.update(str(path.name).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """
    Return the directory of the compiled kernels' on-disk cache.

    ``$NUMBA_CACHE_DIR`` (numba's own setting) when set, else
    ``$XDG_CACHE_HOME/tdectl_ros/numba`` (``~/.cache/tdectl_ros/numba``), then a
    subdirectory named by :func:`source_hash`.
    """
    root = os.environ.get('NUMBA_CACHE_DIR') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'),
        'tdectl_ros', 'numba')
    return Path(root) / source_hash()


# --------------------------------------------------------------------------- compiling
def _entry(name: str) -> Any:
    """Return the kernel function of an entry point (:mod:`.kernels` or :mod:`.plan_kernels`)."""
    fn = getattr(_k, name, None)
    if fn is None:
        from . import plan_kernels
        fn = getattr(plan_kernels, name)
    return fn


def _is_kernel_function(value: Any) -> bool:
    if not isinstance(value, types.FunctionType):
        return False
    module = sys.modules.get(value.__module__)
    return bool(getattr(module, 'KERNEL_MODULE', False))


def _signatures() -> Dict[str, Any]:
    """Return the explicit signature of every entry point and of a law's step."""
    from numba import boolean, float64, int64, types as nt, void
    f1 = float64[:]
    f2 = float64[:, :]
    b1 = boolean[:]
    r1 = nt.Array(float64, 1, 'A', readonly=True)       # inputs a caller may pass read-only
    r2 = nt.Array(float64, 2, 'A', readonly=True)
    i = int64
    law = i(f1, f1, f1, float64, r1, r1, i, r1, r1, r1, i, r1, i, i, f1, i, b1, i, f1)
    fn = nt.FunctionType(law)
    return {
        'law': law,
        'checked_step': i(fn, f1, f1, f1, f1, float64, r1, r1, i, r1, i, i, f1, b1, f1),
        'bound_checked_step': i(f1, f1, f1, f1, float64, r1, r1, i, r1, i, i, f1, b1, f1),
        'batch_step': i(fn, f2, f2, f2, float64, r2, r2, i, r1, r1, r1, r2, i, i, i, f1, b1,
                        f2),
        'plant_step': void(f1, f1, f1, float64, float64, i, r1, r1, r1, i, f1, f1, f1),
        'closed_loop': i(fn, f1, f1, f1, r1, r1, r1, f1, f1, f1, float64, i, i, i, i, i, i,
                         f1, f1, f1, b1, f1, f1, f1, f1),
        'batch_loop': i(fn, f2, f2, f2, r1, r1, r1, f2, f1, f2, float64, i, i, i, i, i, i, i,
                        f1, f1, f1, b1, f2, f2, f2, f2),
        'plan_eval': i(r1, float64, i, f1, f1, f1),
        'log_step': void(f1, f1, f1, f1, f1, f1, f1, float64, r1, r1, i, i),
        'finish': void(f1, f1, float64, r1, r1, i, i),
        'bound_anticipating_step': i(f1, f1, f1, f1, float64, r1, r1, i, r1, i, i, f1, b1, f1,
                                     f1, f1, f1, f1, f1, f1, f1, r1, f1),
    }


_COMPILED: Dict[Any, Any] = {}


def compile_kernel(fn: Any, signature: Any = None, *, bind: Optional[Dict[str, Any]] = None,
                   tag: str = '') -> Any:
    """
    Return ``fn`` compiled by numba, with every kernel function it calls compiled too.

    Each compiled copy runs with a copy of its module's globals in which the
    kernel functions it names are replaced by their compiled versions;
    ``signature`` (explicit: compiled now) or ``None`` (typed from the first
    call, for helpers).  ``bind`` sets more globals of the copy (compiled
    functions), ``tag`` names that copy (its own entry in numba's cache).
    Memoised per function, signature and tag; the cache is :func:`cache_dir`.
    """
    key = (fn, None if signature is None else str(signature), tag)
    with _LOCK:
        done = _COMPILED.get(key)
        if done is not None:
            return done
        numba = numba_module()
        if numba is None:
            raise ConfigError(INSTALL_HINT)
        module = sys.modules[fn.__module__]
        ns = dict(vars(module))
        for name in fn.__code__.co_names:
            value = ns.get(name)
            if value is not fn and _is_kernel_function(value):
                ns[name] = compile_kernel(value)
        ns.update(bind or {})
        copy = types.FunctionType(fn.__code__, ns, fn.__name__, fn.__defaults__,
                                  fn.__closure__)
        copy.__doc__ = fn.__doc__
        copy.__qualname__ = f'{fn.__qualname__}__{tag}' if tag else fn.__qualname__
        options = dict(_k.JIT_OPTIONS)
        saved = numba.config.CACHE_DIR
        numba.config.CACHE_DIR = str(cache_dir())
        try:
            jit = numba.njit(**options) if signature is None else numba.njit(signature, **options)
            compiled = jit(copy)
        finally:
            numba.config.CACHE_DIR = saved
        if fn.__name__ in fn.__code__.co_names:      # a recursive kernel calls itself compiled
            ns[fn.__name__] = compiled
        _COMPILED[key] = compiled
        return compiled


@functools.lru_cache(maxsize=None)
def _group(group: str) -> Tuple[float, Dict[str, Any]]:
    signatures = _signatures()
    t0 = time.perf_counter()
    entries = {name: compile_kernel(_entry(name), signatures[name])
               for name in GROUPS[group]}
    return time.perf_counter() - t0, entries


def numba_kernels(*groups: str) -> types.SimpleNamespace:
    """
    Compile (or load from the cache) the entry points of ``groups``, once per process.

    ``groups`` are keys of :data:`GROUPS` (default: all).  Returns a namespace
    with the compiled entry points (``checked_step``, ``batch_step``,
    ``plant_step``, ``closed_loop``, ``batch_loop``), ``compile_seconds`` (what
    their first compilation or cache load took in this process) and
    ``helpers``: :func:`helper` (a kernel function compiled for the types of
    its first call; for tests).

    Raises
    ------
    ConfigError
        When numba is missing (message: :data:`INSTALL_HINT`).

    """
    entries: Dict[str, Any] = {}
    seconds = 0.0
    for group in groups or tuple(GROUPS):
        spent, compiled = _group(group)
        seconds += spent
        entries.update(compiled)
    helpers = types.SimpleNamespace(**{
        name: compile_kernel(value) for name, value in vars(_k).items()
        if _is_kernel_function(value) and value.__module__ == _k.__name__
        and name not in sum(GROUPS.values(), tuple(BOUND.values()))})
    return types.SimpleNamespace(**entries, helpers=helpers, compile_seconds=seconds)


def compiled_anything() -> bool:
    """Return True when a kernel of this process had to be compiled (not found in the cache)."""
    with _LOCK:
        return any(sum(d.stats.cache_misses.values()) for d in _COMPILED.values())


def _law_tag(step: Callable[..., int]) -> str:
    """
    Return a name for the copies bound to ``step``: its module and name (and source).

    A law outside ``tdectl_ros.core`` (a plugin) is not covered by
    :func:`source_hash`, so its tag carries a hash of its module's source: a
    changed plugin gets a new cache entry instead of a stale one.
    """
    name = f'{step.__module__}.{step.__qualname__}'
    if not step.__module__.startswith('tdectl_ros.core.'):
        try:
            source = Path(sys.modules[step.__module__].__file__ or '').read_bytes()
        except OSError:
            source = name.encode()
        name += '.' + hashlib.sha1(source).hexdigest()[:12]
    return ''.join(c if c.isalnum() else '_' for c in name)


def numba_bound(entry: str, step: Callable[..., int]) -> Any:
    """
    Return the entry ``entry`` (a value of :data:`BOUND`) with the law ``step`` bound, compiled.

    A law passed as an argument costs numba a lookup of its compiled overload
    on every call; bound at compile time, the call is direct.  Once per process
    per law; cached on disk like every entry point.
    """
    law = numba_law(step)
    return compile_kernel(_entry(entry), _signatures()[entry],
                          bind={'LAW': law.dispatcher}, tag=_law_tag(step))


def numba_step(step: Callable[..., int]) -> Any:
    """
    Return :func:`~tdectl_ros.core.kernels.bound_checked_step` of the law ``step``, compiled.

    The real-time step of one robot: the law is bound at compile time, so a
    call costs what the step costs (``bench/bench_core.py``).
    """
    return numba_bound(BOUND['step'], step)


class CompiledLaw:
    """
    A law's compiled step as a first-class function whose address is looked up once.

    The kernels take the law as a ``FunctionType`` argument.  Given a numba
    dispatcher, numba finds the compiled overload for the signature on every
    call (``Dispatcher.get_compile_result``: hashing and normalising the
    signature's types), which cost ~130 us per step, five times the step
    itself.  This object answers numba's protocol for first-class functions
    (``_numba_type_`` for the argument's type, ``__wrapper_address__`` for
    the machine address of the compiled function) from values computed once;
    called from Python it runs the dispatcher.
    """

    __slots__ = ('dispatcher', '_numba_type_', '_address')

    def __init__(self, dispatcher: Any, signature: Any) -> None:
        from numba import types as nt
        self.dispatcher = dispatcher
        self._numba_type_ = nt.FunctionType(signature)
        compiled = dispatcher.get_compile_result(signature)
        self._address: int = compiled.library.get_pointer_to_function(
            compiled.fndesc.llvm_cfunc_wrapper_name)

    def __wrapper_address__(self) -> int:
        """Return the address of the compiled step (numba's wrapper address protocol)."""
        return self._address

    def __call__(self, *args: Any) -> int:
        """Run the step from Python."""
        status: int = self.dispatcher(*args)
        return status


_LAWS: Dict[Any, CompiledLaw] = {}


def numba_law(step: Callable[..., int]) -> CompiledLaw:
    """Return a law's step compiled for :data:`LAW_SIGNATURE` (once per process)."""
    with _LOCK:
        done = _LAWS.get(step)
    if done is None:
        signature = _signatures()['law']
        done = CompiledLaw(compile_kernel(step, signature), signature)
        with _LOCK:
            done = _LAWS.setdefault(step, done)
    return done


def warm_up(backend: str = 'auto', groups: Sequence[str] = (),
            laws: Sequence[Callable[..., int]] = ()) -> float:
    """
    Prepare ``backend`` before any control loop starts; return the seconds it took.

    For numba this compiles the entry points of ``groups`` (default: all of
    :data:`GROUPS`) and the steps ``laws`` or loads them from the cache, once
    per process; ``python`` needs nothing (0.0 is returned).
    """
    if resolve_backend(backend) != 'numba':
        return 0.0
    t0 = time.perf_counter()
    groups = tuple(groups) or tuple(GROUPS)
    numba_kernels(*groups)
    for step in laws:
        numba_law(step)
        for group in groups:
            if group in BOUND:
                numba_bound(BOUND[group], step)
    return time.perf_counter() - t0


# --------------------------------------------------------------------------- in the background
def _units(laws: Sequence[Callable[..., int]], groups: Sequence[str]) -> Tuple[str, ...]:
    """Return the names of the cache's units a warm-up of ``laws`` and ``groups`` fills."""
    units = [f'group-{g}' for g in groups]
    for step in laws:
        units.append(f'law-{_law_tag(step)}')
        units += [f'{group}-{_law_tag(step)}' for group in groups if group in BOUND]
    return tuple(units)


def mark_cached(laws: Sequence[Callable[..., int]], groups: Sequence[str]) -> None:
    """
    Record in the cache that ``laws`` and ``groups`` are in it (after a warm-up here).

    One empty file per unit under ``cache_dir()/ready``: what :func:`is_cached`
    looks for.  Written by the child of :class:`BackgroundCompile` once its
    warm-up has compiled or loaded everything.
    """
    ready = cache_dir() / 'ready'
    ready.mkdir(parents=True, exist_ok=True)
    for unit in _units(laws, groups):
        (ready / unit).touch()


def is_cached(laws: Sequence[Callable[..., int]], groups: Sequence[str]) -> bool:
    """Whether a warm-up of ``laws`` and ``groups`` would only load (see :func:`mark_cached`)."""
    if not numba_available():
        return False
    ready = cache_dir() / 'ready'
    return all((ready / unit).is_file() for unit in _units(laws, groups))


class BackgroundCompile:
    """
    The compiled kernels of a node: loaded before its loop runs, or compiled in another process.

    A loop must never wait for numba while it runs.  Measured with a 1 kHz
    ticker thread beside the load of cached kernels into the same process
    (``import numba`` then the ``step`` group and a law's step, ~0.5 s): the
    ticker was held up to 31-68 ms at a time, 80-110 ticks more than 5 ms late,
    although the switch interval was 0.5 ms (numba holds the interpreter lock
    in C).  So:

    * :meth:`cached` tells whether the on-disk cache holds the kernels (a child
      of an earlier start or ``python -m tdectl_ros.core.warm`` filled it), and
      :meth:`load` loads them into this process, in the caller's thread: a node
      calls it while no loop of it runs (``configure``, ``activate``, before
      the simulator's first step), ~0.5 s;
    * otherwise :meth:`start` runs ``python -m tdectl_ros.core.warm ...`` from a
      thread: a child that compiles the kernels (17-30 s on two cores) without
      this process's interpreter lock and records them in the cache
      (:func:`mark_cached`); then ``on_cached(seconds, compiled)`` runs (in
      that thread) and the node loads them at its next stop of the loop.  A
      failure calls ``on_error(message)``; the node stays on the ``python``
      kernels, which compute the same numbers.
    """

    def __init__(self, laws: Sequence[str] = (), groups: Sequence[str] = (), *,
                 on_cached: Optional[Callable[[float, bool], None]] = None,
                 on_error: Optional[Callable[[str], None]] = None,
                 python: Optional[str] = None):
        self.laws = tuple(laws)
        self.groups = tuple(groups)
        self._on_cached = on_cached
        self._on_error = on_error
        self._python = python or sys.executable

    def _steps(self) -> Tuple[Callable[..., int], ...]:
        from .laws import get_law
        return tuple(get_law(name).kernel.step for name in self.laws)

    def cached(self) -> bool:
        """Whether the kernels are in the on-disk cache (or loaded in this process already)."""
        return self._loaded() or is_cached(self._steps(), self.groups)

    def load(self) -> float:
        """Load (or, when the cache lacks them, compile) the kernels here; return the seconds."""
        interval = sys.getswitchinterval()
        sys.setswitchinterval(min(interval, 5e-4))
        try:
            return warm_up('numba', self.groups, self._steps())
        finally:
            sys.setswitchinterval(interval)

    def start(self) -> None:
        """Fill the cache in a child process, from a daemon thread (see the class)."""
        threading.Thread(target=self._run, name='tdectl-kernels', daemon=True).start()

    def _loaded(self) -> bool:
        """Whether this process has the kernels already (another node loaded them)."""
        if 'numba' not in sys.modules or numba_module() is None:
            return False
        sigs = _signatures()
        with _LOCK:
            have = set(_COMPILED)
        want = {(_entry(entry), str(sigs[entry]), '')
                for group in self.groups for entry in GROUPS[group]}
        for step in self._steps():
            want.add((step, str(sigs['law']), ''))
            want |= {(_entry(BOUND[group]), str(sigs[BOUND[group]]), _law_tag(step))
                     for group in self.groups if group in BOUND}
        return want <= have

    def _run(self) -> None:
        import json
        import subprocess
        t0 = time.perf_counter()
        cmd = [self._python, '-m', 'tdectl_ros.core.warm']
        cmd += [f'--law={name}' for name in self.laws]
        cmd += [f'--group={name}' for name in self.groups]
        try:
            out = subprocess.run(cmd, capture_output=True, text=True, check=False,
                                 cwd=child_cwd())
            if out.returncode != 0:
                lines = (out.stderr or out.stdout).strip().splitlines()
                raise RuntimeError(lines[-1] if lines else f'exit code {out.returncode}')
            compiled = bool(json.loads(out.stdout.strip().splitlines()[-1]).get('compiled'))
        except Exception as err:  # noqa: B902 - any failure leaves the python kernels running
            if self._on_error is not None:
                self._on_error(f'{type(err).__name__}: {err}')
            return
        if self._on_cached is not None:
            self._on_cached(time.perf_counter() - t0, compiled)
