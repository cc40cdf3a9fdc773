"""
The machinery of the parameter table: a row (:class:`ParamSpec`), how a value is checked.

A section of the table is a frozen dataclass whose fields are made by
:func:`param`: each field's metadata carries the description, the unit, the
bounds (open or closed), the choices (a :mod:`~tdectl_ros.core.modes` Enum, or
a provider such as the law registry), whether it is read-only at run time,
whether it holds one value per joint, and which nodes declare it.  The
sections themselves live with their owners: the control sections in
:mod:`tdectl_ros.core.config`, the nodes' own in :mod:`tdectl_ros.ros.sections`;
:mod:`tdectl_ros.core.config` assembles the one table from both.

Values are checked here, the same way for files, ROS parameters and runtime
updates: the type a ROS node would declare, finiteness, the choices, the
bounds; every refusal names the parameter, what was expected and what was got.
"""

from dataclasses import dataclass, Field, field, fields, MISSING
from enum import Enum
import math
from typing import Any, Callable, List, Optional, Tuple, Type

from .errors import ConfigError
from .modes import choices, Mode, parse_mode

__all__ = ['CONTROLLER', 'SIM_ROBOT', 'RECORDER', 'PLAYER', 'GUARD', 'NODES', 'LOOP_NODES',
           'ROS_OWNED_KEYS', 'ParamSpec', 'param', 'field_spec', 'section_specs', 'is_ros_owned']

#: The nodes that declare parameters from this table.
CONTROLLER, SIM_ROBOT, RECORDER, PLAYER, GUARD = (
    'controller', 'sim_robot', 'recorder', 'player', 'command_guard')
NODES = (CONTROLLER, SIM_ROBOT, RECORDER, PLAYER, GUARD)
LOOP_NODES = (CONTROLLER, SIM_ROBOT)    # the closed loop's configuration: both loop nodes

#: Keys of a parameter file that belong to ROS itself (never an error).
ROS_OWNED_KEYS = ('use_sim_time', 'start_type_description_service')
_ROS_OWNED_PREFIXES = ('qos_overrides.',)


def is_ros_owned(key: str) -> bool:
    """Return whether a parameter-file key belongs to ROS itself (never an error)."""
    return key in ROS_OWNED_KEYS or key.startswith(_ROS_OWNED_PREFIXES)


def param(default: Any, description: str, unit: str = '', *, lo: Optional[float] = None,
          hi: Optional[float] = None, lo_open: bool = False, hi_open: bool = False,
          mode: Optional[Type[Mode]] = None, read_only: bool = False, per_joint: bool = False,
          nodes: Tuple[str, ...] = LOOP_NODES,
          choices_of: Optional[Callable[[], Tuple[str, ...]]] = None) -> Any:
    """
    Return a dataclass field that is a row of the table: its default and its metadata.

    ``lo``/``hi`` bound the value (open with ``lo_open``/``hi_open``), ``mode``
    names its Enum, ``nodes`` the nodes that declare it; a list default is
    stored as a tuple (the sections are frozen).
    """
    meta = {'description': description, 'unit': unit, 'min': lo, 'max': hi,
            'min_open': lo_open, 'max_open': hi_open, 'mode': mode, 'read_only': read_only,
            'per_joint': per_joint, 'nodes': nodes, 'choices_of': choices_of}
    if isinstance(default, list):
        return field(default_factory=lambda: tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ParamSpec:
    """
    One row of the parameter table.

    ``kind`` is the type a ROS node declares (``bool``, ``int``, ``float``,
    ``str``, ``float[]``, ``str[]``); ``choices`` lists the allowed strings of a
    mode; ``min``/``max`` are bounds, open where ``min_open``/``max_open``;
    ``nodes`` names the nodes that declare the parameter.
    """

    name: str
    default: Any
    description: str
    unit: str
    min: Optional[float]  # noqa: A003 (ROS descriptor vocabulary)
    max: Optional[float]  # noqa: A003
    min_open: bool
    max_open: bool
    mode: Optional[Type[Mode]]
    read_only: bool
    per_joint: bool
    nodes: Tuple[str, ...]
    choices_of: Optional[Callable[[], Tuple[str, ...]]] = None

    @property
    def section(self) -> str:
        """Return the part before the first dot ('' for top-level parameters)."""
        return self.name.split('.')[0] if '.' in self.name else ''

    @property
    def choices(self) -> Tuple[str, ...]:
        """Return the allowed strings (a mode's, or those of the row's provider; else empty)."""
        if self.mode is not None:
            return choices(self.mode)
        if self.choices_of is not None:
            return self.choices_of()
        return ()

    @property
    def kind(self) -> str:
        """ROS type of the parameter."""
        d = self.default
        if isinstance(d, bool):
            return 'bool'
        if isinstance(d, int):
            return 'int'
        if isinstance(d, float):
            return 'float'
        if isinstance(d, str):
            return 'str'
        if d and isinstance(d[0], str):
            return 'str[]'
        return 'float[]'

    def get(self, config: Any) -> Any:
        """Read this parameter from a config."""
        obj: Any = config
        for part in self.name.split('.'):
            obj = getattr(obj, part)
        return obj

    @staticmethod
    def plain(value: Any) -> Any:
        """Return ``value`` as a file or ROS parameter holds it (list, str, number)."""
        if isinstance(value, Enum):
            return value.value
        if isinstance(value, tuple):
            return list(value)
        return value

    @property
    def bounds_text(self) -> str:
        """Return the bounds as ``> 0.0, <= 1.0`` (empty without bounds)."""
        parts = []
        if self.min is not None:
            parts.append(f"{'>' if self.min_open else '>='} {self.min!r}")
        if self.max is not None:
            parts.append(f"{'<' if self.max_open else '<='} {self.max!r}")
        return ', '.join(parts)

    @property
    def full_description(self) -> str:
        """Return the description with unit, choices and bounds, as shown in ROS tools."""
        text = self.description
        if self.unit:
            text += f' [{self.unit}]'
        if self.choices:
            text += f"; one of: {', '.join(self.choices)}"
        if self.bounds_text:
            text += f'; {self.bounds_text}'
        if self.per_joint:
            text += '; one value per joint'
        return text

    def coerce(self, value: Any, where: str = '') -> Any:
        """
        Check the type, choices and bounds of one value; return it normalised.

        Raises
        ------
        ConfigError
            Naming the parameter, what was expected and what was got.

        """
        value = _coerce_type(self, value, where)
        _check_bounds(self, value, where)
        return value


def _coerce_type(spec: ParamSpec, value: Any, where: str) -> Any:
    name = f'{where}{spec.name}'
    kind = spec.kind
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{name}: expected true or false, got {value!r}')
        return value
    if kind == 'int':
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f'{name}: expected an integer, got {value!r}')
        return value
    if kind == 'float':
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f'{name}: expected a number ({spec.unit or "no unit"}), '
                              f'got {value!r}')
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f'{name}: expected a finite number, got {value!r}')
        return value
    if kind == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{name}: expected a string, got {value!r}')
        if spec.mode is not None:
            return parse_mode(spec.mode, value, name)
        if spec.choices_of is None and spec.choices and value not in spec.choices:
            raise ConfigError(f'{name}: expected one of {list(spec.choices)}, got {value!r}')
        # choices from a provider (the law registry) are checked by a rule, which can say
        # more (e.g. which plugin failed to load)
        return value
    if isinstance(value, (str, bytes)) or not hasattr(value, '__iter__'):
        raise ConfigError(f'{name}: expected a list, got {value!r}')
    items = list(value)
    if kind == 'str[]':
        if not all(isinstance(v, str) for v in items):
            raise ConfigError(f'{name}: expected a list of strings, got {items!r}')
        return tuple(items)
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in items):
        raise ConfigError(f'{name}: expected a list of numbers, got {items!r}')
    arr = [float(v) for v in items]
    if not all(math.isfinite(v) for v in arr):
        raise ConfigError(f'{name}: expected finite numbers, got {arr!r}')
    return tuple(arr)


def _check_bounds(spec: ParamSpec, value: Any, where: str) -> None:
    if spec.min is None and spec.max is None:
        return
    values = value if isinstance(value, tuple) else (value,)
    lo, hi = spec.min, spec.max
    for v in values:
        low_bad = lo is not None and (v < lo or (spec.min_open and v == lo))
        high_bad = hi is not None and (v > hi or (spec.max_open and v == hi))
        if low_bad or high_bad:
            shown = list(values) if isinstance(value, tuple) else value
            parts = spec.bounds_text.replace(', ', ' and ')
            raise ConfigError(f'{where}{spec.name}: expected values {parts}, got {shown}')


def field_spec(f: 'Field[Any]', prefix: str = '') -> ParamSpec:
    """Return the row of one :func:`param` field, named ``prefix`` + its name."""
    m = f.metadata
    default = f.default_factory() if f.default_factory is not MISSING else f.default
    return ParamSpec(prefix + f.name, default, m['description'], m['unit'], m['min'], m['max'],
                     m['min_open'], m['max_open'], m['mode'], m['read_only'], m['per_joint'],
                     m['nodes'], m['choices_of'])


def section_specs(cls: type, prefix: str) -> List[ParamSpec]:
    """Return the rows of a section (a dataclass of :func:`param` fields), ``prefix`` + name."""
    return [field_spec(f, prefix) for f in fields(cls)]
