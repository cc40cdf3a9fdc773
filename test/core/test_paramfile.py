"""
Parameter files and values: ROS's scalar rule, the bounds, the node-key match.

The scalar table is ROS's own (``rcl_yaml_param_parser``, ``get_value``):
what ``strtoll`` / ``strtod`` read whole is a number, so ``1.0e300`` is a
float here as it is for the nodes (YAML 1.1, PyYAML's default, makes it a
string).
"""

import math
import resource
import time

import pytest

from tdectl_ros.core import ConfigError, load_config
from tdectl_ros.core.paramfile import (keys_for, load_yaml, MAX_DEPTH, MAX_FILE_BYTES,
                                       node_key_matches, parse_scalar, parse_value,
                                       read_params_file)


@pytest.mark.parametrize('text, value', [
    ('1.0e300', 1e300), ('1e3', 1000.0), ('-2.5', -2.5), ('.5', 0.5), ('1.', 1.0),
    ('0x1p3', 8.0), ('inf', math.inf), ('-.inf', -math.inf),
    ('12', 12), ('-3', -3), ('0x1f', 31), ('017', 15), ('09', 9.0),
    ('99999999999999999999', 1e20),          # beyond int64: strtoll fails, strtod reads it
    ('true', True), ('yes', True), ('On', True), ('off', False), ('N', False),
    ('1e400', '1e400'), ('1e-400', '1e-400'),   # strtod's range error: a string
    ('null', 'null'), ('~', '~'), ('', ''), ('1_000', '1_000'), ('abc', 'abc'),
])
def test_scalars_follow_the_ros_rule(text, value):
    got = parse_scalar(text)
    assert got == value and type(got) is type(value)


def test_nan_quoted_and_tagged_scalars():
    assert math.isnan(parse_scalar('.nan')) and math.isnan(parse_scalar('nan'))
    assert parse_scalar('1.0', quoted=True) == '1.0'
    assert parse_value('!!str 2.0') == '2.0'
    assert parse_value("'true'") == 'true'
    assert parse_value('[1.0, 1.0e300]') == [1.0, 1e300]


@pytest.mark.parametrize('text, match', [
    ('[1.0, 2]', 'expected every item of one type'),
    ('[[1.0], [2.0]]', 'ROS arrays do not nest'),
    ('{a: 1}', 'expected a value or a list, got a mapping'),
    ('[1.0', 'not valid YAML'),
])
def test_bad_values(text, match):
    with pytest.raises(ConfigError, match=match):
        parse_value(text, 'gains.k1')


def test_a_file_number_is_a_number_for_tdectl_as_for_the_nodes(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    gains:\n      k2: [1.0e300, 20.0]\n')
    # a number (refused by the gain's range), not "expected a list of numbers"
    with pytest.raises(ConfigError, match=r'gains.k2: expected values > 0.0 and <= 100000.0, '
                                          r'got \[1e\+300, 20.0\]'):
        load_config(path)


def _bounded(path):
    """Read ``path``; return (error message, seconds, peak RSS growth in bytes)."""
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    with pytest.raises(ConfigError) as info:
        read_params_file(path)
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) * 1024
    return str(info.value), time.perf_counter() - start, grown


def _alias_bomb(levels=9):
    lines = ['/**:', '  ros__parameters:', '    a0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol]']
    for i in range(1, levels):
        lines.append(f'    a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']')
    return '\n'.join(lines) + '\n'


@pytest.mark.parametrize('name, make, match', [
    ('deep list', lambda: 'a: ' + '[' * 20000 + ']' * 20000, 'nesting'),
    ('deep block', lambda: ''.join(f'{" " * i}k{i}:\n' for i in range(40)) + ' ' * 40 + 'v: 1\n',
     f'at most {MAX_DEPTH} nested levels'),
    ('alias bomb', _alias_bomb, r'aliases \(\*a0\) are not supported'),
    ('huge', lambda: '/**:\n  ros__parameters:\n    x: "' + 'a' * MAX_FILE_BYTES + '"\n',
     f'at most {MAX_FILE_BYTES} bytes'),
    ('binary', lambda: b'\x00\xff\xfe\x80' * 100, 'UTF-8 text'),
    ('text', lambda: 'hello world, not a parameter file\n', 'expected a ROS 2 parameter file'),
    ('yaml error', lambda: '/**:\n  ros__parameters:\n    a: [1.0\n', 'not valid YAML at line'),
    ('two documents', lambda: 'a: 1\n---\nb: 2\n', 'expected one YAML document'),
    ('duplicate key', lambda: '/**:\n  ros__parameters:\n    a: 1\n    a: 2\n', "'a' given twice"),
])
def test_any_file_is_one_line_in_bounded_time_and_memory(tmp_path, name, make, match):
    path = tmp_path / 'f.yaml'
    data = make()
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    message, seconds, grown = _bounded(path)
    assert '\n' not in message and len(message) < 400, message
    assert str(path) in message
    assert __import__('re').search(match, message), message
    assert seconds < 5.0, (name, seconds)
    assert grown < 200e6, (name, grown)


def test_missing_file():
    with pytest.raises(ConfigError, match='cannot read the parameter file'):
        read_params_file('/nonexistent/dir/p.yaml')


def test_sections_keep_the_node_keys_in_file_order(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n'
                    'ns:\n  node:\n    ros__parameters:\n      b:\n        c: 2.0\n')
    sections = read_params_file(path)
    assert [(s.node, s.params) for s in sections] == [('/**', {'a': 1}),
                                                      ('ns/node', {'b.c': 2.0})]


@pytest.mark.parametrize('key, plain, namespaced', [
    ('/**', True, True), ('**', True, True), ('/*', True, False), ('*', True, False),
    ('tde_controller', True, False), ('/tde_controller', True, False),
    ('/ns/tde_controller', False, True), ('ns/tde_controller', False, True),
    ('/ns/*', False, True), ('/*/tde_controller', False, True),
    ('/**/tde_controller', True, True),
    ('controller', False, False), ('/tde_controller/x', False, False),
    ('tde_controll.r', False, False),      # '.' is literal, not a regex
])
def test_node_keys_match_as_ros_matches_them(key, plain, namespaced):
    assert node_key_matches(key, '/tde_controller') is plain
    assert node_key_matches(key, '/ns/tde_controller') is namespaced


def test_keys_for_a_node_all_match_it():
    for fqn in ('/tde_controller', '/ns/tde_controller'):
        assert all(node_key_matches(k, fqn) for k in keys_for(fqn))


def test_load_yaml_keeps_the_text_of_keys():
    assert load_yaml('1.0: x\ntrue: z\n') == {'1.0': 'x', 'true': 'z'}
