"""
A seeded fuzz of every command-line entry point: 0 tracebacks, every run bounded.

Every ``tdectl`` subcommand and the node executables (``controller``,
``sim_robot``, ``recorder``, ``player``, ``command_guard``) get random
arguments and files: numbers at and beyond every edge (``0``, ``-1``,
``nan``, ``inf``, ``1e12``, ``1.0e300``, ``0x10``, text), files that are
binary, empty, unrelated text, YAML errors, 20 000-deep lists, alias bombs,
files over the size limit, parameter files keyed for another node, folders,
``/dev/full`` and paths under ``/dev/null``.  Each case runs in its own
process with an address-space limit (``RLIMIT_AS``) and a deadline: a run
still going after ``RUN_SECONDS`` (a node, a valid long computation) gets
SIGINT and must then end within ``GRACE_SECONDS``.  A case fails on a
``Traceback`` in its output, a death by signal, a hang, or an exit code that
is not 0, 1 (a check that fails, by design), 2 (bad input) or 130
(interrupted).

Short by default (``SHORT_CASES``, a pass over every entry point, ~1 min);
``TDECTL_FUZZ=long`` runs ``LONG_CASES`` (``TDECTL_FUZZ_CASES=N`` to choose)
and prints the numbers: cases, tracebacks, the longest run, the peak memory.
``TDECTL_FUZZ_SEED`` changes the seed (default 20), ``TDECTL_FUZZ_ONLY=29,80``
runs only those cases of the sequence.
"""

from concurrent.futures import ThreadPoolExecutor
import os
import random
import signal
import subprocess
import sys
import time

import pytest

SEED = int(os.environ.get('TDECTL_FUZZ_SEED', '20'))
LONG = os.environ.get('TDECTL_FUZZ', '') == 'long'
SHORT_CASES = 32
LONG_CASES = 600
CASES = int(os.environ.get('TDECTL_FUZZ_CASES', LONG_CASES if LONG else SHORT_CASES))
#: Address-space limit of every case (numba and LLVM reserve ~1 GB of it at start).
MEMORY_LIMIT = 6 * 1024 ** 3
RUN_SECONDS = 4.0
GRACE_SECONDS = 20.0
EXIT_CODES = {0, 1, 2, 130}

NUMBERS = ['0', '-1', '1', '2', '0.5', '0.05', '1e-3', '1e-6', '1e3', '1e6', '1e9', '1e12',
           '1e300', '1.0e300', '1e400', 'inf', '-inf', 'nan', '.nan', '.inf', 'abc', '',
           '0x10', '017', '-0.0', '99999999999999999999', '3', '10', '0.2', '1_0']
SMALL = ['0.05', '0.1', '0.2', '1', '2', '3']
WORDS = ['proposed', 'tdc', 'pd', 'mpc', 'recommended', 'paper_case1', 'x', '--', '-', '""',
         "'", '[', '{', '&a', '*a', 'ü', '%s', '\x01', 'a' * 300]
TDECTL = {
    'simulate': [('--config', 'config'), ('--controller', 'word'), ('--duration', 'small'),
                 ('--duration', 'num'), ('--period', 'num'), ('--csv', 'out'),
                 ('--mape-guard', 'num'), ('--quiet', None), ('--bound', 'file'),
                 ('--set', 'set')],
    'check-gains': [('', 'config'), ('--config', 'config'), ('--where', 'where'),
                    ('--criterion', 'criterion'), ('--points', 'points'),
                    ('--range', 'range'), ('--set', 'set')],
    'params': [('--write', 'out')],
    'layouts': [('--joints', 'word'), ('--config', 'config'), ('--output', 'outdir')],
    'demo': [('--config', 'config'), ('--duration', 'small'), ('--duration', 'num'),
             ('--output', 'outdir'), ('--set', 'set')],
    'analyze': [('', 'bag'), ('--compare', 'bag'), ('--output', 'outdir'), ('--csv', 'out'),
                ('--mape-guard', 'num'), ('--settle-time', 'num'), ('--no-plots', None),
                ('--bound', 'file'), ('--recover', None)],
    'bound': [('--config', 'config'), ('--grid', 'num'), ('--duration', 'small'),
              ('--duration', 'num'), ('--output', 'outdir'), ('--max-iter', 'num'),
              ('--no-figure', None), ('--set', 'set')],
    'tune': [('--config', 'config'), ('--budget', 'small'), ('--budget', 'num'),
             ('--robust', 'small'), ('--duration', 'small'), ('--duration', 'num'),
             ('--seed', 'num'), ('--output', 'out'), ('--population', 'num'),
             ('--scheduler', 'address'), ('--workers', 'num'), ('--chunk-size', 'num'),
             ('--quiet', None), ('--compare', 'config'), ('--gains', 'word')],
    'study': [('--config', 'config'), ('--draws', 'small'), ('--draws', 'num'),
              ('--duration', 'small'), ('--duration', 'num'), ('--vary', 'word'),
              ('--seed', 'num'), ('--output', 'outdir'), ('--scheduler', 'address'),
              ('--chunk-size', 'num'), ('--no-figure', None), ('--quiet', None)],
    'reproduce': [('--output', 'outdir'), ('--quick', None), ('--no-figures', None),
                  ('--no-ablations', None), ('--doc', 'out')],
    'anticipation': [('--output', 'outdir'), ('--quick', None), ('--draws', 'num'),
                     ('--no-figures', None), ('--doc', 'out')],
}
NODES = {
    'controller': ('controller_node', ['control_period', 'law', 'limits.effort_max',
                                       'gains.k1', 'safety.joint_state_timeout',
                                       'loop.lockstep', 'io.joint_states_topic']),
    'sim_robot': ('sim_node', ['sim.command_timeout', 'sim.duration', 'control_period',
                               'sim.fake_driver', 'plant.model']),
    'recorder': ('recorder_node', ['recorder.output_dir', 'recorder.topics',
                                   'recorder.chunk_size', 'recorder.bag_name']),
    'player': ('player_node', ['player.bag', 'player.rate', 'player.start_offset',
                               'player.loop', 'player.remap']),
    'command_guard': ('guard_node', ['guard.timeout', 'guard.effort_max', 'guard.message',
                                     'guard.deadman_topic', 'guard.deadman_message']),
}
ENTRY_POINTS = [f'tdectl {c}' for c in TDECTL] + list(NODES)


def _write_files(root):
    """Create the pool of input files; return {name: path}."""
    files = {}

    def put(name, data):
        path = root / name
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
        files[name] = str(path)

    params = '/**:\n  ros__parameters:\n    limits:\n      effort_max: [1.0, 1.0]\n'
    put('good.yaml', params)
    put('other_node.yaml', params.replace('/**', 'controller'))
    put('binary.dat', bytes(random.Random(1).getrandbits(8) for _ in range(4096)))
    put('empty.yaml', '')
    put('text.txt', 'remember the milk\n')
    put('yaml_error.yaml', '/**:\n  ros__parameters:\n    a: [1.0\n')
    put('deep.yaml', 'a: ' + '[' * 20000 + ']' * 20000)
    bomb = ['/**:', '  ros__parameters:', '    a0: &a0 [lol, lol, lol, lol, lol, lol, lol]']
    bomb += [f'    a{i}: &a{i} [' + ', '.join([f'*a{i - 1}'] * 9) + ']' for i in range(1, 10)]
    put('bomb.yaml', '\n'.join(bomb) + '\n')
    put('huge.yaml', '/**:\n  ros__parameters:\n    x: "' + 'a' * (2 << 20) + '"\n')
    put('mixed.yaml', '/**:\n  ros__parameters:\n    gains:\n      k1: [1, 2.0]\n')
    put('bad_value.yaml', '/**:\n  ros__parameters:\n    control_period: 0.0\n')
    put('big_number.yaml', '/**:\n  ros__parameters:\n    gains:\n      k2: [1.0e300, 2.0]\n')
    put('long_run.yaml', '/**:\n  ros__parameters:\n    simulation:\n      duration: 1.0e12\n')
    put('summary.yaml', 'bound: [1, 2]\n')
    (root / 'a_dir').mkdir()
    files['a_dir'] = str(root / 'a_dir')
    (root / 'not_a_bag').mkdir()
    (root / 'not_a_bag' / 'metadata.yaml').write_text('rosbag2_bagfile_information: 3\n')
    files['not_a_bag'] = str(root / 'not_a_bag')
    files['missing'] = str(root / 'missing.yaml')
    files['/dev/null'] = '/dev/null'
    files['/dev/zero'] = '/dev/zero'
    return files


def _value(rng, kind, files, tmp):
    pick = rng.choice
    if kind == 'num':
        return pick(NUMBERS)
    if kind == 'small':
        return pick(SMALL)
    if kind == 'word':
        return pick(WORDS)
    if kind == 'points':
        return pick(['2', '3', '9', '1', '0', '-5', '100000', '1e3', 'nan', 'x'])
    if kind == 'range':
        return [pick(NUMBERS), pick(NUMBERS)]
    if kind == 'where':
        return pick(['both', 'workspace', 'trajectory', 'nowhere'])
    if kind == 'criterion':
        return pick(['norm', 'spectral_radius', 'x'])
    if kind in ('config', 'file', 'bag'):
        choices = list(files.values()) + ['recommended', 'paper_case1', 'no_such_config',
                                          '/abs/missing.yaml']
        return pick(choices)
    if kind == 'out':
        return pick([str(tmp / 'out.csv'), '/dev/full', '/dev/null/x.csv', files['a_dir'],
                     str(tmp / 'deeper' / 'x'), '/proc/version'])
    if kind == 'outdir':
        return pick([str(tmp / 'outdir'), '/dev/null/x', files['text.txt'], '/proc'])
    if kind == 'address':
        return pick(['tcp://127.0.0.1:1', 'tcp://127.0.0.1:x', 'nonsense', 'tcp://:0',
                     'inproc://nothing', 'tcp://127.0.0.1:99999'])
    if kind == 'set':
        name = pick(['gains.k1', 'gains.k2', 'control_period', 'law', 'simulation.duration',
                     'limits.effort_max', 'joints', 'nosuch.param', 'gains'])
        value = pick(NUMBERS + ['[1.0, 2.0]', '[1, 2.0]', '[[1.0]]', '{a: 1}', '[',
                                'true', 'tdc', '*a', '&a x', '[1.0e300, 1.0]'])
        return pick([f'{name}={value}', name, f'={value}'])
    raise AssertionError(kind)


def tdectl_case(rng, command, files, tmp):
    """Return the argv of one random ``tdectl COMMAND`` run."""
    argv = ['tdectl', command]
    options = TDECTL[command]
    for _ in range(rng.randint(0, 4)):
        flag, kind = rng.choice(options)
        value = None if kind is None else _value(rng, kind, files, tmp)
        argv += [flag] if flag else []
        if value is not None:
            argv += value if isinstance(value, list) else [value]
    # work that is valid must stay short: the small durations and counts
    if command in ('tune', 'study', 'demo', 'bound') and rng.random() < 0.7:
        argv += ['--duration', rng.choice(SMALL[:3])]
    if command == 'tune' and rng.random() < 0.7:
        argv += ['--budget', '2', '--robust', '1']
    if command == 'study' and rng.random() < 0.5:
        argv += ['--draws', '2']
    if rng.random() < 0.1:
        argv.insert(rng.randint(2, len(argv)), rng.choice(['--nosuch', '-x', '--help', 'extra']))
    return [a for a in argv if a != '']


def node_case(rng, executable, files, tmp):
    """Return the argv of one random node run (``python -m tdectl_ros.ros.<module>``)."""
    module, params = NODES[executable]
    argv = [sys.executable, '-m', f'tdectl_ros.ros.{module}']
    if rng.random() < 0.05:
        return argv + [rng.choice(['--help', '-h'])]
    argv.append('--ros-args')
    for _ in range(rng.randint(0, 4)):
        what = rng.random()
        if what < 0.4:
            name = rng.choice(params)
            value = rng.choice(NUMBERS + ['[1.0, 2.0]', '[1, 2]', 'true', 'none', 'omni',
                                          'vector3', 'joy', files['a_dir'], '/dev/null/x',
                                          files['not_a_bag'], '[a, b]', "''"])
            argv += ['-p', f'{name}:={value}']
        elif what < 0.8:
            argv += ['--params-file', rng.choice(list(files.values()))]
        elif what < 0.9:
            argv += ['-r', rng.choice(['__ns:=/fuzz', '__node:=other', 'a:=b', 'bad'])]
        else:
            argv += [rng.choice(['-p', '--params-file', '-r', 'x', '--log-level', 'bogus'])]
    return argv


#: Sets the address-space limit, then becomes the case (no preexec_fn: cases run from threads).
_LIMITED = ('import os, resource, sys; '
            'resource.setrlimit(resource.RLIMIT_AS, (int(sys.argv[1]), int(sys.argv[1]))); '
            'os.execv(sys.argv[2], sys.argv[2:])')


def run_case(argv, cwd):
    """Run one case; return (exit code or -signal, seconds, peak RSS bytes, output text)."""
    if argv[0] == 'tdectl':
        argv = [sys.executable, '-m', 'tdectl_ros.cli', *argv[1:]]
    out_path = cwd / 'output.txt'
    with open(out_path, 'wb') as out:
        start = time.monotonic()
        proc = subprocess.Popen([sys.executable, '-c', _LIMITED, str(MEMORY_LIMIT), *argv],
                                stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                cwd=cwd)
        interrupted = killed = False
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            elapsed = time.monotonic() - start
            if not interrupted and elapsed > RUN_SECONDS:
                proc.send_signal(signal.SIGINT)
                interrupted = True
            elif interrupted and not killed and elapsed > RUN_SECONDS + GRACE_SECONDS:
                proc.kill()
                killed = True
            time.sleep(0.02)
        seconds = time.monotonic() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    with open(out_path, 'rb') as fh:
        text = fh.read(200_000).decode('utf-8', 'replace')
    if killed:
        text += '\n[fuzz: no exit within the grace period after SIGINT: killed]'
    return proc.returncode, seconds, usage.ru_maxrss * 1024, text


def _cases(rng, files, tmp):
    """Yield ``(entry point, argv)`` for every case, drawn in order from ``rng``."""
    for k in range(CASES):
        entry = ENTRY_POINTS[k % len(ENTRY_POINTS)] if k < len(ENTRY_POINTS) else \
            rng.choice(ENTRY_POINTS)
        if entry.startswith('tdectl '):
            yield entry, tdectl_case(rng, entry.split(' ', 1)[1], files, tmp)
        else:
            yield entry, node_case(rng, entry, files, tmp)


def test_fuzz_every_entry_point(tmp_path, monkeypatch):
    pytest.importorskip('rclpy')
    monkeypatch.setenv('TDECTL_FUZZ_CHILD', '1')
    files = _write_files(tmp_path)
    rng = random.Random(SEED)
    failures, longest, peak = [], (0.0, None), (0, None)
    counts = {}
    cases = list(enumerate(_cases(rng, files, tmp_path)))   # drawn first: seeded, in order
    only = os.environ.get('TDECTL_FUZZ_ONLY')                 # e.g. "29,80": re-run those
    if only:
        keep = {int(k) for k in only.split(',')}
        cases = [c for c in cases if c[0] in keep]

    def run(item):
        k, (entry, argv) = item
        cwd = tmp_path / f'case{k}'
        cwd.mkdir()
        return k, entry, argv, run_case(argv, cwd)

    # two at a time: each case mostly waits for its process (imports, a node's spin)
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(run, cases))
    for k, entry, argv, (code, seconds, rss, text) in results:
        counts[code] = counts.get(code, 0) + 1
        if seconds > longest[0]:
            longest = (seconds, argv)
        if rss > peak[0]:
            peak = (rss, argv)
        bad = []
        if 'Traceback (most recent call last)' in text:
            bad.append('traceback')
        interrupted = seconds > RUN_SECONDS
        if code not in EXIT_CODES and not (interrupted and code == -signal.SIGINT):
            bad.append(f'exit {code}')     # (a SIGINT as the run ended is its exit status)
        if '[fuzz: no exit' in text:
            bad.append('hang')
        if bad:
            failures.append((k, entry, argv, bad, text[-1500:]))
    print(f'\nfuzz (seed {SEED}): {len(cases)} cases over {len(ENTRY_POINTS)} entry points, '
          f'{len(failures)} failing, '
          f'{sum("traceback" in f[3] for f in failures)} with a traceback; exit codes {counts}; '
          f'longest {longest[0]:.1f} s ({" ".join(longest[1] or [])[:200]}); peak RSS '
          f'{peak[0] / 1e6:.0f} MB ({" ".join(peak[1] or [])[:200]})')
    listing = '\n'.join(f'case {k} [{entry}] {bad}: {" ".join(argv)[:300]}'
                        for k, entry, argv, bad, _ in failures)
    tails = '\n\n'.join(f'case {k}:\n{tail}' for k, _, _, _, tail in failures[:5])
    report = f'{listing}\n\n{tails}'
    assert not failures, f'{len(failures)} failing case(s):\n{report}'
