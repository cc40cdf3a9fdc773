"""
ROS parameters of the nodes, from the one parameter table of :mod:`tdectl_ros.core.config`.

Each node declares the rows of the table whose ``nodes`` name it
(:func:`declare_node_parameters`): type from the default, the description
with unit, choices and bounds, a ``FloatingPointRange`` / ``IntegerRange`` for
scalar bounds (ROS ranges are closed; open bounds are enforced by the table),
``read_only`` from the table.  It then reads one typed, frozen
:class:`~tdectl_ros.core.config.Config` (:func:`read_config`); nothing is
validated here that the table does not validate.

A parameter-file key that is not in the table is an error with a
suggestion (rclpy alone would ignore it); keys of the table that another
node declares are ignored, so one file can configure every node.

Regenerate the README table with ``tdectl params --write README.md``.
"""

import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence

from tdectl_ros.core.config import (Config, node_params, NODES, param_table, ParamSpec,
                                    ROS_OWNED_KEYS, unknown_key_error)
from tdectl_ros.core.errors import ConfigError

__all__ = ['declare_node_parameters', 'descriptor_for', 'read_config', 'render_markdown_table',
           'run_params', 'to_overrides', 'usage', 'wants_help', 'updates_from']


def _float_range(spec: ParamSpec):
    from rcl_interfaces.msg import FloatingPointRange

    big = sys.float_info.max
    lo = -big if spec.min is None else float(spec.min)
    hi = big if spec.max is None else float(spec.max)
    return [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]


def _int_range(spec: ParamSpec):
    from rcl_interfaces.msg import IntegerRange

    lo = -(2 ** 63) if spec.min is None else int(spec.min)
    hi = 2 ** 63 - 1 if spec.max is None else int(spec.max)
    return [IntegerRange(from_value=lo, to_value=hi, step=0)]


def descriptor_for(spec: ParamSpec, *, read_only: Optional[bool] = None):
    """Return the ``ParameterDescriptor`` of one row of the table."""
    from rcl_interfaces.msg import ParameterDescriptor

    desc = ParameterDescriptor(
        name=spec.name, description=spec.full_description,
        read_only=spec.read_only if read_only is None else read_only)
    if spec.choices:
        desc.additional_constraints = f"one of: {', '.join(spec.choices)}"
    has_range = spec.min is not None or spec.max is not None
    if has_range and spec.kind == 'float':
        desc.floating_point_range = _float_range(spec)
    elif has_range and spec.kind == 'int':
        desc.integer_range = _int_range(spec)
    return desc


def declare_node_parameters(node: Any, node_kind: str, *, all_read_only: bool = False
                            ) -> None:
    """
    Declare the parameters of ``node_kind`` on ``node`` with the table's defaults.

    Parameters
    ----------
    node : rclpy.node.Node
        The node (its parameter overrides, from files and ``-p``, apply).
    node_kind : str
        One of :data:`tdectl_ros.core.config.NODES`.
    all_read_only : bool
        Declare every parameter read-only (nodes that fix their configuration
        at start: the simulator, the recorder, the player, the guard).

    Raises
    ------
    ConfigError
        For an override of the wrong type or a key the table does not know.

    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException

    specs = node_params(node_kind)
    params = [(s.name, s.plain(s.default), descriptor_for(s, read_only=True if all_read_only
                                                          else None)) for s in specs]
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    known = {s.name for s in param_table()}
    for key in overrides:
        if key not in known and key not in ROS_OWNED_KEYS and not key.startswith(
                'qos_overrides.'):
            raise unknown_key_error(key, f'{node.get_name()}: ')
    # The table's bounds and choices first: a value outside a ROS range would
    # otherwise fail inside declare_parameters with rclpy's own exception.
    by_name = {s.name: s for s in specs}
    for key, override in overrides.items():
        spec = by_name.get(key)
        value = _plain(getattr(override, 'value', override))
        if spec is not None and value is not None and not (
                spec.kind.startswith('float') and _ints_only(value)):
            spec.coerce(value, f'{node.get_name()}: ')
    try:
        node.declare_parameters('', params)
    except InvalidParameterValueException as err:     # pragma: no cover - checked above
        raise ConfigError(f'{node.get_name()}: {err}') from None
    except InvalidParameterTypeException as err:
        # An override of the wrong type, typically `k1: [1, 2]` for a float list.
        name = str(err).rsplit(':', 1)[-1].strip()
        spec = {s.name: s for s in specs}.get(name)
        kind = spec.kind if spec is not None else '?'
        hint = ' (write 2.0, not 2)' if kind.startswith('float') else ''
        raise ConfigError(f'{name}: expected a {kind} value{hint}; {err}') from None


def _ints_only(value: Any) -> bool:
    """Whether ``value`` is an int or a list of ints (ROS refuses it for a float: its message)."""
    items = value if isinstance(value, list) else [value]
    return bool(items) and all(isinstance(v, int) and not isinstance(v, bool) for v in items)


def _plain(value: Any) -> Any:
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    return list(value)   # array.array / numpy array / list -> list


def read_config(node: Any, node_kind: str) -> Config:
    """
    Read the declared parameters of ``node`` and return the validated ``Config``.

    Parameters the node does not declare take the table's defaults.

    Raises
    ------
    tdectl_ros.core.ConfigError
        With the table's message (field, expected, got) if a rule fails.

    """
    flat = {s.name: _plain(node.get_parameter(s.name).value) for s in node_params(node_kind)}
    return Config.from_params(flat, source=node.get_name())


def updates_from(params: Sequence[Any]) -> Dict[str, Any]:
    """Return ``{name: plain value}`` of rclpy ``Parameter`` objects (a set request)."""
    return {p.name: _plain(p.value) for p in params}


def to_overrides(config: Config, extra: Optional[Mapping[str, Any]] = None) -> List[Any]:
    """
    Return ``rclpy.parameter.Parameter`` overrides that reproduce ``config``.

    ``extra`` adds or replaces values by name (e.g. ``{'loop.lockstep': True}``).
    """
    from rclpy.parameter import Parameter

    values = dict(config.to_params())
    values.update(extra or {})
    return [Parameter(name, value=ParamSpec.plain(value)) for name, value in values.items()]


def _fmt(value: Any) -> str:
    value = ParamSpec.plain(value)
    if isinstance(value, list):
        return '[' + ', '.join(_fmt(v) for v in value) + ']'
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    return repr(value)


def _range_text(spec: ParamSpec) -> str:
    if spec.choices:
        return ', '.join(spec.choices)
    return spec.bounds_text


_SHORT = {'controller': 'ctrl', 'sim_robot': 'sim', 'recorder': 'rec', 'player': 'play',
          'command_guard': 'guard'}


def render_markdown_table() -> str:
    """Render the whole parameter table as markdown (for the README)."""
    rows = ['| parameter | nodes | default | unit | range / choices | read-only | description |',
            '|---|---|---|---|---|---|---|']
    for spec in param_table():
        nodes = ', '.join(_SHORT[n] for n in spec.nodes)
        desc = spec.description.replace('|', '\\|')
        rows.append(f'| `{spec.name}` | {nodes} | `{_fmt(spec.default)}` | {spec.unit} | '
                    f'{_range_text(spec)} | {"yes" if spec.read_only else ""} | {desc} |')
    return '\n'.join(rows)


def render_law_bounds() -> str:
    """Render each law's rate bounds on its gains (markdown), as the table checks them."""
    from tdectl_ros.core.laws import all_laws
    rows = ['| law | gains bounded by the control period L (each value, per joint) |', '|---|---|']
    for spec in all_laws().values():
        parts = []
        for r in spec.rate_gains:
            scale = 'L' if r.order == 1 else f'L^{r.order}'
            parts.append(f'`{r.gain}` < {"Mbar" if r.per_mbar else "1"} / {scale}')
        rows.append(f'| `{spec.name}` | {", ".join(parts) if parts else "none"} |')
    return '\n'.join(rows)


def wants_help(argv: Optional[Sequence[str]]) -> bool:
    """Whether ``argv`` asks for help (``-h``/``--help`` before any ``--ros-args``)."""
    args = list(sys.argv[1:] if argv is None else argv[1:])
    if '--ros-args' in args:
        args = args[:args.index('--ros-args')]
    return any(a in ('-h', '--help') for a in args)


def usage(node_kind: str, program: str, summary: str) -> str:
    """Return the ``--help`` text of a node: what it does and every parameter it declares."""
    if node_kind not in NODES:
        raise ConfigError(f'node: expected one of {list(NODES)}, got {node_kind!r}')
    lines = [f'usage: {program} [--ros-args [--params-file FILE] [-p NAME:=VALUE] ...]', '',
             summary, '', 'parameters (name, type, default; read-only ones marked ro):']
    for spec in node_params(node_kind):
        ro = ' ro' if spec.read_only else ''
        lines.append(f'  {spec.name} ({spec.kind}{ro}) = {_fmt(spec.default)}')
        lines.append(f'      {spec.full_description}')
    lines += ['', 'The same parameters, for every node, in the README and `tdectl params`.']
    return '\n'.join(lines)


README_BEGIN = '<!-- parameter table: generated by tdectl params -->'
README_END = '<!-- end of the parameter table -->'


def readme_with_table(text: str) -> str:
    """Return ``text`` (the README) with the table between the markers regenerated."""
    head, sep, rest = text.partition(README_BEGIN)
    _, sep2, tail = rest.partition(README_END)
    if not sep or not sep2:
        raise ValueError(f'README: expected the markers {README_BEGIN!r} and {README_END!r}')
    return (f'{head}{README_BEGIN}\n{render_markdown_table()}\n\n'
            f'Besides its range, a gain must keep the discrete law from reversing within one '
            f'period; each law says which of its gains that bounds:\n\n'
            f'{render_law_bounds()}\n{README_END}{tail}')


def run_params(*, write: Optional[str] = None) -> int:
    """Print the parameter table, or regenerate it in the README file ``write``."""
    from pathlib import Path

    if write:
        from tdectl_ros.core.paramfile import read_text
        path = Path(write)
        if not path.is_file():
            raise ConfigError(f'--write {write}: expected the README file to update')
        path.write_text(readme_with_table(read_text(path, 'README')))
        print(f'wrote {path}')
    else:
        print(render_markdown_table())
    return 0
