"""
ROS 2 parameter files and values, read with bounds and with the scalar rule of ROS itself.

The nodes get their parameter files and ``-p`` values from ROS's own parser
(``rcl_yaml_param_parser``); ``tdectl`` reads the same files (``--config``)
and ``--set`` values here.  So that one file means the same to both, this
module applies ROS's rule for a scalar (``parse.c``, ``get_value``), not
PyYAML's YAML 1.1 resolver:

* quoted (``'...'``, ``"..."``) or tagged ``!!str``: a string;
* ``y Y yes Yes YES true True TRUE on On ON`` (and the ``n``/``no``/``false``/
  ``off`` family): a bool;
* what C's ``strtoll(s, 0)`` reads whole (``12``, ``-3``, ``0x1f``, ``017``
  octal): an integer;
* what C's ``strtod`` reads whole without a range error (``1.0e300``, ``1e3``,
  ``.5``, ``inf``, ``nan``, ``0x1p3``) or ``.inf``/``.nan``: a float (so
  ``1.0e300`` is a number, where YAML 1.1 makes it a string);
* anything else (``null``, ``~``, ``1e400``, an empty value): a string.

As in ROS, a sequence holds scalars of one type, sequences do not nest, and
aliases are refused.  Bounds, whatever the file holds: at most
:data:`MAX_FILE_BYTES` read, mappings and sequences nested at most
:data:`MAX_DEPTH` deep, at most :data:`MAX_NODES` values; the document is
built from the parser's events without recursion, so neither a deep file nor
an alias bomb costs more than the file's size.  Every error is a one-line
:class:`~tdectl_ros.core.errors.ConfigError` naming the file, the line and
what was expected.

A file is a list of :class:`Section`: the node key path (``/**``,
``tde_controller``, ``/ns/node``) and its flat ``ros__parameters``.
:func:`node_key_matches` is ROS's match of a key against a node's fully
qualified name (``/*`` one name token, ``/**`` any number of them).
"""

from dataclasses import dataclass
import math
from pathlib import Path
import re
import sys
from typing import Any, Dict, Iterable, List, Optional, Pattern, Tuple, Union

from .errors import ConfigError

__all__ = ['MAX_DEPTH', 'MAX_FILE_BYTES', 'MAX_NODES', 'Section', 'load_yaml',
           'node_key_matches', 'node_key_regex', 'parse_scalar', 'parse_value',
           'read_params_file', 'sections_of']

#: Largest parameter file read (bytes); the shipped ones are a few kB.
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of mappings and sequences.
MAX_DEPTH = 32
#: Most values (scalars, mappings, sequences) in one document.
MAX_NODES = 100_000
#: The key under which a node's parameters sit.
PARAMS_KEY = 'ros__parameters'
_STR_TAG = 'tag:yaml.org,2002:str'
_TRUE = frozenset('y Y yes Yes YES true True TRUE on On ON'.split())
_FALSE = frozenset('n N no No NO false False FALSE off Off OFF'.split())
_YAML_INF_NAN = frozenset(['.nan', '.NaN', '.NAN', '.inf', '.Inf', '.INF', '+.inf', '+.Inf',
                           '+.INF', '-.inf', '-.Inf', '-.INF'])
# strtoll with base 0: hexadecimal, octal (a leading 0) or decimal, whole.
_INT = re.compile(r'[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)\Z')
# strtod: decimal, hexadecimal, infinity or nan, whole.
_DEC = re.compile(r'[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?\Z')
_HEX = re.compile(r'([+-]?)0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)([pP][+-]?\d+)?\Z')
_INF_NAN = re.compile(r'[+-]?(inf|infinity|nan(\([0-9A-Za-z_]*\))?)\Z', re.IGNORECASE)
_I64 = (-(2 ** 63), 2 ** 63 - 1)


def _strtod(text: str) -> Optional[float]:
    """Return what C's ``strtod`` reads from the whole of ``text``, or None (not whole, ERANGE)."""
    if _INF_NAN.match(text):
        body = text.lstrip('+-').lower()
        value = math.nan if body.startswith('nan') else math.inf
        return -value if text.startswith('-') else value
    hexa = _HEX.match(text)
    if hexa:
        sign, mantissa, exponent = hexa.groups()
        try:
            value = float.fromhex(f'{sign}0x{mantissa}{exponent or "p0"}')
        except OverflowError:
            return None
        digits = mantissa
    elif _DEC.match(text):
        value = float(text)
        digits = text.split('e')[0].split('E')[0]
    else:
        return None
    if math.isinf(value):
        return None                         # overflow: ERANGE
    nonzero = any(c not in '0.+-xX' for c in digits)
    if (value == 0.0 and nonzero) or 0.0 < abs(value) < sys.float_info.min:
        return None                         # underflow: ERANGE
    return value


def parse_scalar(text: str, *, quoted: bool = False, tag: Optional[str] = None) -> Any:
    """
    Return the value ROS gives a scalar: a bool, an int, a float or a string.

    Parameters
    ----------
    text : str
        The scalar as written (without quotes).
    quoted : bool
        Whether it was quoted (then it is a string).
    tag : str, optional
        Its YAML tag; ``tag:yaml.org,2002:str`` (``!!str``) makes a string.

    """
    if quoted or tag in (_STR_TAG, '!!str'):
        return text
    if text in _TRUE:
        return True
    if text in _FALSE:
        return False
    if _INT.match(text):
        whole = int(text, 0) if not re.match(r'[+-]?0[0-7]+\Z', text) else int(text, 8)
        if _I64[0] <= whole <= _I64[1]:
            return whole
    if text in _YAML_INF_NAN:
        special = math.nan if 'n' in text.lower().lstrip('.+-')[:1] else math.inf
        return -special if text.startswith('-') else special
    number = _strtod(text)
    return text if number is None else number


def _where(mark: Any) -> str:
    return f'line {mark.line + 1}, column {mark.column + 1}' if mark is not None else 'the end'


def _yaml_error(source: str, err: Exception) -> ConfigError:
    """One line from a PyYAML error: where, and what the parser expected."""
    problem = getattr(err, 'problem', None) or getattr(err, 'reason', None) or str(err)
    mark = getattr(err, 'problem_mark', None)
    context = getattr(err, 'context', None)
    text = f'{context}: {problem}' if context else str(problem)
    text = ' '.join(str(text).split())[:200]
    return ConfigError(f'{source}: not valid YAML at {_where(mark)}: {text}')


def load_yaml(text: str, source: str = '<string>') -> Any:
    """
    Build one YAML document from ``text`` with ROS's scalar rule and this module's bounds.

    Mappings become dicts (keys are strings), sequences lists; an empty
    document is None.

    Raises
    ------
    ConfigError
        For a YAML error, an alias, more than one document, a nesting deeper
        than :data:`MAX_DEPTH`, more than :data:`MAX_NODES` values, a key
        that is not a scalar, or a key given twice in one mapping.

    """
    import yaml

    loader = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
    # container, pending key
    stack: List[Tuple[Union[Dict[str, Any], List[Any]], Optional[str], Any]] = []
    root: List[Any] = []
    documents = 0
    count = 0

    def add(value: Any, mark: Any) -> None:
        if not stack:
            root.append(value)
            return
        container, key, _ = stack[-1]
        if isinstance(container, list):
            container.append(value)
            return
        if key is None:
            if not isinstance(value, (str, bool, int, float)):
                raise ConfigError(f'{source}: at {_where(mark)}: expected a scalar key, got a '
                                  f'{type(value).__name__}')
            name = value if isinstance(value, str) else str(value).lower() \
                if isinstance(value, bool) else str(value)
            if name in container:
                raise ConfigError(f'{source}: at {_where(mark)}: key {name!r} given twice')
            stack[-1] = (container, name, mark)
            return
        container[key] = value
        stack[-1] = (container, None, None)

    try:
        for event in yaml.parse(text, Loader=loader):
            kind = type(event).__name__
            mark = event.start_mark
            if kind == 'DocumentStartEvent':
                documents += 1
                if documents > 1:
                    raise ConfigError(f'{source}: at {_where(mark)}: expected one YAML '
                                      'document, found a second one')
            elif kind == 'AliasEvent':
                raise ConfigError(f'{source}: at {_where(mark)}: aliases (*{event.anchor}) are '
                                  'not supported in parameter files (ROS refuses them too)')
            elif kind == 'ScalarEvent':
                count += 1
                quoted = event.style in ("'", '"')
                value = parse_scalar(event.value, quoted=quoted, tag=event.tag)
                if stack and isinstance(stack[-1][0], dict) and stack[-1][1] is None:
                    value = event.value     # a key: the text as written
                add(value, mark)
            elif kind in ('MappingStartEvent', 'SequenceStartEvent'):
                count += 1
                if len(stack) >= MAX_DEPTH:
                    raise ConfigError(f'{source}: at {_where(mark)}: expected at most '
                                      f'{MAX_DEPTH} nested levels of mappings and sequences')
                stack.append(({} if kind == 'MappingStartEvent' else [], None, mark))
            elif kind in ('MappingEndEvent', 'SequenceEndEvent'):
                container, _, _ = stack.pop()
                add(container, mark)
            if count > MAX_NODES:
                raise ConfigError(f'{source}: expected at most {MAX_NODES} values, the file '
                                  'holds more')
    except yaml.YAMLError as err:
        raise _yaml_error(source, err) from None
    return root[0] if root else None


@dataclass(frozen=True)
class Section:
    """
    The ``ros__parameters`` of one node key of a parameter file.

    ``node`` is the key path as ROS reads it (``/**``, ``tde_controller``,
    ``ns/node`` for nested keys); ``params`` the flat parameters (nested
    namespaces joined with dots).
    """

    node: str
    params: Dict[str, Any]


def _flatten(prefix: str, value: Any, out: Dict[str, Any], source: str) -> None:
    if isinstance(value, dict):
        if not value and prefix:
            raise ConfigError(f'{source}: {prefix}: expected a value or parameters, got an '
                              'empty mapping')
        for k, v in value.items():
            _flatten(f'{prefix}.{k}' if prefix else str(k), v, out, source)
        return
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if any(isinstance(v, (list, dict)) for v in value):
            raise ConfigError(f'{source}: {prefix}: expected a list of scalars (ROS arrays do '
                              'not nest)')
        if len(kinds) > 1:
            names = sorted(k.__name__ for k in kinds)
            raise ConfigError(f'{source}: {prefix}: expected every item of one type (ROS '
                              f'arrays are of one type), got {", ".join(names)}')
    out[prefix] = value


def sections_of(doc: Any, source: str = '<string>') -> List[Section]:
    """
    Return the node sections of a parsed parameter file, in file order.

    Raises
    ------
    ConfigError
        If the document is not a mapping of node keys, a node key holds
        something other than ``ros__parameters`` or nested node keys, or no
        ``ros__parameters`` is found.

    """
    if not isinstance(doc, dict):
        got = 'an empty file' if doc is None else f'a {type(doc).__name__} ({_short(doc)})'
        raise ConfigError(f'{source}: expected a ROS 2 parameter file (<node>: ros__parameters: '
                          f'...), got {got}')
    out: List[Section] = []
    stray: List[str] = []
    todo: List[Tuple[str, Any]] = [(k, v) for k, v in doc.items()]
    while todo:
        path, value = todo.pop(0)
        if path.split('/')[-1] == PARAMS_KEY:
            raise ConfigError(f'{source}: ros__parameters needs a node key above it (/**: '
                              'ros__parameters: ...)')
        if not isinstance(value, dict):
            stray.append(f'{path} holds {_short(value)}')
            continue
        nested = []
        for k, v in value.items():
            if k == PARAMS_KEY:
                if not isinstance(v, dict):
                    raise ConfigError(f'{source}: {path}: ros__parameters must be a mapping, '
                                      f'got {_short(v)}')
                flat: Dict[str, Any] = {}
                _flatten('', v, flat, source)
                out.append(Section(path, flat))
            else:
                nested.append((f'{path.rstrip("/")}/{k.lstrip("/")}', v))
        todo[:0] = nested
    if not out:
        seen = f' ({stray[0]})' if stray else ''
        raise ConfigError(f'{source}: expected a ROS 2 parameter file (<node>: ros__parameters: '
                          f'...), found no ros__parameters{seen}')
    if stray:
        raise ConfigError(f'{source}: expected node keys holding ros__parameters, but '
                          f'{stray[0]}')
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + '...'


def read_text(path: Union[str, Path], what: str = 'parameter file') -> str:
    """
    Return the text of a file of at most :data:`MAX_FILE_BYTES` bytes.

    Raises
    ------
    ConfigError
        If it cannot be read, is larger, or is not UTF-8 text.

    """
    path = Path(path)
    try:
        with open(path, 'rb') as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ConfigError(f'{path}: cannot read the {what} '
                          f'({err.strerror or type(err).__name__})') from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(f'{path}: expected a {what} of at most {MAX_FILE_BYTES} bytes, the '
                          'file is larger')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ConfigError(f'{path}: expected a {what} in UTF-8 text, found a byte '
                          f'0x{data[err.start]:02x} at offset {err.start} (a binary file?)'
                          ) from None


def read_params_file(path: Union[str, Path]) -> List[Section]:
    """
    Read a ROS 2 parameter file: its node sections in file order.

    Raises
    ------
    ConfigError
        One line naming the file: unreadable, too large, not text, not YAML,
        beyond the bounds, or not a parameter file.

    """
    source = str(path)
    return sections_of(load_yaml(read_text(path), source), source)


def parse_value(text: str, name: str = 'value') -> Any:
    """
    Parse one parameter value as ``-p NAME:=VALUE`` is parsed: a scalar or a flow list.

    Raises
    ------
    ConfigError
        For a value that is not YAML, or a list of mixed types or nested lists.

    """
    if len(text) > MAX_FILE_BYTES:
        raise ConfigError(f'{name}: expected a value of at most {MAX_FILE_BYTES} characters')
    doc = load_yaml(text, name)
    if doc is None:
        return ''
    if isinstance(doc, dict):
        raise ConfigError(f'{name}: expected a value or a list, got a mapping {_short(doc)}')
    out: Dict[str, Any] = {}
    _flatten(name, doc, out, 'value')
    return out[name]


def node_key_regex(key: str) -> Pattern[str]:
    r"""
    Return the regular expression ROS matches a node key against (a whole match).

    The key gets a leading ``/``; each ``/*`` becomes one name token
    ``(/\w+)``, so ``/**`` is any number of them; the rest is literal.
    """
    key = key if key.startswith('/') else '/' + key
    parts = key.split('/*')
    body = parts[0] and re.escape(parts[0])
    for part in parts[1:]:
        star = part.startswith('*')
        rest = part[1:] if star else part
        body += r'(/\w+)' + ('*' if star else '') + re.escape(rest)
    return re.compile(body, re.ASCII)


def node_key_matches(key: str, fqn: str) -> bool:
    """Whether the parameter-file node ``key`` applies to the node named ``fqn`` (``/ns/name``)."""
    return node_key_regex(key).fullmatch(fqn) is not None


def keys_for(fqn: str) -> List[str]:
    """Return the node keys a file could use for the node ``fqn``: ``/**``, ``fqn``, its name."""
    name = fqn.rsplit('/', 1)[-1]
    ns = fqn[:-len(name)].rstrip('/')
    keys = ['/**', fqn]
    if not ns:
        keys += [name, '/*']
    else:
        keys += [f'{ns}/*', f'/**/{name}']
    return keys


def unmatched(sections: Iterable[Section], fqn: str) -> bool:
    """Whether no section of a file applies to the node ``fqn``."""
    return not any(node_key_matches(s.node, fqn) for s in sections)
