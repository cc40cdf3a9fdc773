"""
Linters: ament_flake8, ament_pep257 and mypy, as ``colcon test`` would run them.

ament_pep257's default ("ament") convention is pydocstyle with every check on
except D100-D107 (missing docstrings), D203, D212 and D404. As D212 is off and
D213 is on, a multi-line docstring's summary goes on the line after the
opening quotes; D400/D401 want that summary to end with a period and to be in
the imperative mood; numpy-style sections ("Parameters" over a dashed rule)
are checked (D406/D407), including a blank line after the last one (D413).
"""

from pathlib import Path


ROOT = Path(__file__).resolve().parent.parent
CANDIDATES = ['tdectl_ros', 'test', 'bench', 'launch', 'setup.py']
TARGETS = [str(ROOT / p) for p in CANDIDATES if (ROOT / p).exists()]


def _run_captured(capsys, func, *args, **kwargs):
    """Call ``func`` and return its result with everything it printed."""
    # capsys rather than redirect_stdout: flake8 writes to sys.stdout.buffer.
    capsys.readouterr()
    result = func(*args, **kwargs)
    captured = capsys.readouterr()
    return result, captured.out + captured.err


def test_flake8(monkeypatch, capsys):
    from ament_flake8.main import main_with_errors

    # ament_flake8 walks the working directory to exclude dot/underscore dirs.
    monkeypatch.chdir(ROOT)
    (rc, errors), output = _run_captured(
        capsys, main_with_errors,
        argv=['--config', str(ROOT / 'setup.cfg'), '--linelength', '99', *TARGETS])
    assert 'files checked' in output
    assert rc == 0 and not errors, (
        f'{len(errors)} flake8 error(s):\n' + '\n'.join(errors))


def test_pep257(monkeypatch, capsys):
    from ament_pep257.main import main

    monkeypatch.chdir(ROOT)
    rc, output = _run_captured(capsys, main, argv=TARGETS)
    assert 'checking ' in output
    assert rc == 0, f'pep257 errors:\n{output}'


def test_mypy(monkeypatch):
    # The whole package: core, loop, nodes, analysis, CLI.
    from mypy import api

    monkeypatch.chdir(ROOT)
    stdout, stderr, rc = api.run(['--config-file', str(ROOT / 'setup.cfg'),
                                  str(ROOT / 'tdectl_ros')])
    assert rc == 0, f'mypy failed (exit {rc}):\n{stdout}{stderr}'
