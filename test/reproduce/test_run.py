"""``tdectl reproduce`` end to end (quick, through the command line)."""

import pytest

from tdectl_ros import cli
from tdectl_ros.analysis import plots
from tdectl_ros.reproduce import run_reproduction


def test_quick_reproduction_through_the_cli(tmp_path, capsys):
    out, doc = tmp_path / 'out', tmp_path / 'docs' / 'reproduction.md'
    rc = cli.main(['reproduce', '--quick', '--no-figures', '--output', str(out),
                   '--doc', str(doc)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert printed.startswith('# Table II: paper vs this reproduction')
    assert (out / 'table2.md').is_file() and (out / 'table2.csv').is_file()
    text = doc.read_text()
    assert 'QUICK RUN' in text and 'No figures were written' in text
    assert f'--output {out} --quick --doc {doc} --no-figures' in text
    assert not list(out.glob('**/*.png'))


def test_missing_matplotlib_fails_before_the_study(tmp_path, monkeypatch, capsys):
    def no_spec(name, *args, **kwargs):
        return None if name == 'matplotlib' else real(name, *args, **kwargs)
    import importlib.util
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, 'find_spec', no_spec)
    with pytest.raises(plots.MatplotlibMissing, match=r'pip install "tdectl_ros\[plot\]"'):
        run_reproduction(tmp_path, quick=True, log=pytest.fail)   # no study line logged
    # the command prints it as one line and exits 2
    assert cli.main(['reproduce', '--quick', '--output', str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'tdectl_ros[plot]' in err[0]
    assert not (tmp_path / 'table2.md').exists()
