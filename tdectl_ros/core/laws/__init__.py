"""
The registry of control laws: the law modules, and the laws other packages install.

Every law is one module that exports ``LAWS``, a tuple of
:class:`~.spec.LawSpec` (:mod:`.spec` says what a law declares).  This
registry lists the package's own law modules (:data:`BUILTIN`) and nothing
else about them; every other part of the package asks :func:`get_law`.

Laws from other packages.  As ros2_controllers loads controllers as plugins
by name, a law shipped in another installed Python package registers through
the entry-point group :data:`ENTRY_POINT_GROUP`; its object is a module with
``LAWS``, a :class:`~.spec.LawSpec` or a sequence of them, e.g. in that
package's ``pyproject.toml``::

    [project.entry-points."tdectl_ros.laws"]
    my_pd = "my_package.my_pd"

and ``law: my_pd`` (the spec's ``name``) then selects it in every tool and
node.  A plugin that does not load, or whose law is not a valid
:class:`~.spec.LawSpec`, or that reuses a name, is left out with a one-line
reason (:func:`plugin_problems`); selecting its law is then an error that
names the plugin and the reason.
"""

from dataclasses import replace
from importlib import import_module
import threading
from types import MappingProxyType
from typing import Any, Dict, List, Mapping, Optional, Tuple, TYPE_CHECKING

from .spec import ChangeKind, Kernel, KernelContext, LawSpec, Layout, RampFields, RateGain
from ..errors import ConfigError

if TYPE_CHECKING:  # pragma: no cover
    from ..config import Config

__all__ = ['BUILTIN', 'DEFAULT_LAW', 'ENTRY_POINT_GROUP', 'ChangeKind', 'Kernel',
           'KernelContext', 'Layout', 'LawSpec', 'RampFields', 'RateGain', 'get_law', 'law_names',
           'law_params', 'all_laws', 'plugin_problems', 'refresh']

#: The package's law modules, in the order of the ``law`` parameter's choices.
BUILTIN: Tuple[str, ...] = ('backstepping', 'model_backstepping', 'tdc', 'pd', 'anticipating')
#: The law of a configuration that names none (``config/recommended.yaml``).
DEFAULT_LAW = 'proposed'
#: The entry-point group through which other packages install laws.
ENTRY_POINT_GROUP = 'tdectl_ros.laws'

_LOCK = threading.Lock()
_REGISTRY: Optional[Mapping[str, LawSpec]] = None
_PROBLEMS: List[str] = []


def _specs_of(obj: Any, where: str) -> Tuple[LawSpec, ...]:
    if isinstance(obj, LawSpec):
        return (obj,)
    laws = getattr(obj, 'LAWS', obj)
    if isinstance(laws, (list, tuple)) and laws and all(isinstance(s, LawSpec) for s in laws):
        return tuple(laws)
    raise TypeError(f'{where}: expected a module with LAWS (LawSpec entries), a LawSpec or a '
                    f'sequence of them, got {type(obj).__name__}')


def _entry_points() -> List[Any]:
    from importlib.metadata import entry_points
    eps: Any = entry_points()
    if hasattr(eps, 'select'):
        return list(eps.select(group=ENTRY_POINT_GROUP))
    return list(eps.get(ENTRY_POINT_GROUP, ()))     # pragma: no cover - Python < 3.10


def _build() -> Tuple[Mapping[str, LawSpec], List[str]]:
    registry: Dict[str, LawSpec] = {}
    problems: List[str] = []
    for name in BUILTIN:
        module = import_module(f'{__name__}.{name}')
        for spec in _specs_of(module, module.__name__):
            registry[spec.name] = replace(spec, module=module.__name__)
    for ep in _entry_points():
        where = f'law plugin {ep.name!r} ({ep.value})'
        try:
            specs = _specs_of(ep.load(), where)
            for spec in specs:
                if not (isinstance(spec.kernel, Kernel) and callable(spec.params)):
                    raise TypeError(f'law {spec.name!r}: expected a Kernel and a params '
                                    'function')
                if spec.name in registry:
                    raise ValueError(f'law {spec.name!r} is already defined by '
                                     f'{registry[spec.name].module or "tdectl_ros"}')
        except Exception as err:  # noqa: B902 - any failure of a plugin leaves it out
            problems.append(f'{where} was not loaded: {type(err).__name__}: '
                            f'{str(err).splitlines()[0] if str(err) else ""}')
            continue
        for spec in specs:
            registry[spec.name] = replace(spec, module=spec.module or ep.value)
    return MappingProxyType(registry), problems


def all_laws() -> Mapping[str, LawSpec]:
    """Return every law by name: the package's, then the plugins' (loaded once)."""
    global _REGISTRY
    with _LOCK:
        if _REGISTRY is None:
            _REGISTRY, problems = _build()
            _PROBLEMS[:] = problems
        return _REGISTRY


def refresh() -> None:
    """Forget the loaded registry (after installing a plugin in a running process)."""
    global _REGISTRY
    with _LOCK:
        _REGISTRY = None
        _PROBLEMS.clear()


def law_names() -> Tuple[str, ...]:
    """Return the law names (the ``law`` parameter's choices)."""
    return tuple(all_laws())


def plugin_problems() -> Tuple[str, ...]:
    """Return one line per law plugin that was left out, with the reason."""
    all_laws()
    return tuple(_PROBLEMS)


def get_law(name: str) -> LawSpec:
    """
    Return the law ``name``.

    Raises
    ------
    ConfigError
        If no law has that name (the message lists them, and names any plugin
        that failed to load).

    """
    registry = all_laws()
    try:
        return registry[name]
    except KeyError:
        extra = ''.join(f'; {p}' for p in _PROBLEMS)
        raise ConfigError(f'law: expected one of {list(registry)}, got {name!r}{extra}'
                          ) from None


def law_params(cfg: 'Config') -> Any:
    """Build the parameter dataclass of ``cfg.law`` (per-joint values as ``(n,)`` arrays)."""
    return get_law(cfg.law).params(cfg)
