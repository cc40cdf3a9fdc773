"""
``--scheduler ADDRESS`` that no Dask scheduler answers is one line, within seconds, naming it.

Before: Dask's client retried a refused connection for its 120 s timeout, then
a 58-line chained traceback.  The address is probed first (TCP, 3 s at most).
"""

import socket
import time

import pytest

from tdectl_ros.cli import main

pytest.importorskip('distributed')


def _closed_port():
    """Return a loopback port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.mark.parametrize('command', [
    ['study', '--config', 'recommended', '--draws', '1', '--duration', '0.1', '--quiet',
     '--no-figure'],
    ['tune', '--config', 'recommended', '--budget', '2', '--robust', '1', '--duration', '0.1',
     '--quiet'],
])
@pytest.mark.parametrize('address, says', [
    ('tcp://127.0.0.1:{port}', 'cannot connect (Connection refused)'),
    ('tcp://127.0.0.1:notaport', 'expected tcp://HOST:PORT'),
    ('nonsense', 'expected tcp://HOST:PORT'),
])
def test_an_unreachable_scheduler_is_one_line_within_seconds(tmp_path, capsys, command, address,
                                                             says):
    address = address.format(port=_closed_port())
    out = ['--output', str(tmp_path / ('t.yaml' if command[0] == 'tune' else 'study'))]
    start = time.perf_counter()
    assert main([*command, *out, '--scheduler', address]) == 2
    seconds = time.perf_counter() - start
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and 'Traceback' not in err, err
    assert err.startswith(f'tdectl {command[0]}: error: --scheduler {address}: ') and says in err
    assert seconds < 10.0, seconds
    print(f'{address}: {seconds:.2f} s')
