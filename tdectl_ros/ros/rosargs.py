"""
The ROS arguments of a node's command line, read before rclpy is: its parameter files and name.

rclpy applies a ``--params-file`` only through the node keys that match the
node (``/**``, ``/*``, the node's name, ``/ns/name``; see
:func:`tdectl_ros.core.paramfile.node_key_matches`) and silently ignores the
rest: a file keyed for another node, an unrelated YAML file or an empty one
leaves the node on its defaults, which for a controller are the default
torque limits.  :func:`check_params_files` reads every file given after
``--ros-args`` with the bounded reader (so ROS's own parser never sees a
binary file or an alias bomb) and refuses a file none of whose node keys
matches the node, in one line that names the file, the keys found and the
keys that would configure the node.

Only the standard library and :mod:`tdectl_ros.core.paramfile` (no rclpy).
"""

from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.paramfile import keys_for, node_key_matches, read_params_file, Section

__all__ = ['RosArgs', 'check_params_files', 'parse_ros_args']

# ROS flags that take one value (rcl/arguments.c).
_WITH_VALUE = frozenset(['-r', '--remap', '-p', '--param', '--params-file', '-e', '--enclave',
                         '--log-level', '--log-file-name', '--log-config-file'])


@dataclass
class RosArgs:
    """What a command line's ROS arguments say about one node."""

    params_files: List[str] = field(default_factory=list)
    name: Optional[str] = None          # from a __node / __name remap
    namespace: Optional[str] = None     # from a __ns remap

    def fqn(self, default_name: str) -> str:
        """Return the node's fully qualified name (``/ns/name``)."""
        name = self.name or default_name
        ns = (self.namespace or '/').rstrip('/')
        if ns and not ns.startswith('/'):
            ns = '/' + ns
        return f'{ns}/{name}'


def _ros_segments(argv: Sequence[str]) -> List[str]:
    """Return the tokens between each ``--ros-args`` and the next ``--`` (or the end)."""
    out: List[str] = []
    inside = False
    for token in argv:
        if token == '--ros-args':
            inside = True
        elif token == '--' and inside:
            inside = False
        elif inside:
            out.append(token)
    return out


def _remap(rule: str, default_name: str, args: RosArgs) -> None:
    target, sep, rest = rule.partition(':')
    if sep and not rest.startswith('='):
        # a node-specific rule: "node:from:=to"
        if target != default_name:
            return
        rule = rest
    src, sep, dst = rule.partition(':=')
    if not sep:
        return
    if src in ('__node', '__name'):
        args.name = dst
    elif src == '__ns':
        args.namespace = dst


def parse_ros_args(argv: Sequence[str], default_name: str) -> RosArgs:
    """Return the parameter files and name remaps of ``argv`` that apply to ``default_name``."""
    args = RosArgs()
    tokens = _ros_segments(argv)
    i = 0
    while i < len(tokens):
        flag = tokens[i]
        value = tokens[i + 1] if i + 1 < len(tokens) else None
        if flag in _WITH_VALUE:
            i += 2
            if value is None:
                continue          # rcl reports a trailing flag itself
            if flag == '--params-file':
                args.params_files.append(value)
            elif flag in ('-r', '--remap'):
                _remap(value, default_name, args)
            continue
        i += 1
    return args


def _describe(key: str) -> str:
    shown = key if key.startswith('/') else '/' + key
    return f'{key!r} (wildcards)' if '*' in key else f'{key!r} (the node {shown})'


def check_params_files(argv: Sequence[str], default_name: str
                       ) -> Tuple[RosArgs, List[Tuple[str, List[Section]]]]:
    """
    Read every ``--params-file`` of ``argv`` and refuse one that does not configure the node.

    Returns the parsed arguments and ``(file, sections)`` per file, so the
    caller can check again against the name the node really got.

    Raises
    ------
    ConfigError
        For a file that cannot be read or is not a parameter file (the
        bounded reader's message), or whose node keys match none of the
        node's names: ``<file>: configures no node named /ns/name: ...``.

    """
    args = parse_ros_args(argv, default_name)
    files = [(path, read_params_file(path)) for path in args.params_files]
    check_sections(files, args.fqn(default_name))
    return args, files


def check_sections(files: Sequence[Tuple[str, List[Section]]], fqn: str) -> None:
    """Raise if a file's node keys all miss the node named ``fqn``."""
    for path, sections in files:
        if any(node_key_matches(s.node, fqn) for s in sections):
            continue
        found = ', '.join(_describe(s.node) for s in sections)
        raise ConfigError(
            f'{path}: configures no node named {fqn}, so this node would run on its defaults: '
            f'its node keys are {found}; a file for this node is keyed '
            f"{' or '.join(repr(k) for k in keys_for(fqn))}")
