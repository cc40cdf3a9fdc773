"""``tdectl anticipation`` end to end (``--quick``, through the command line)."""

import sys

import pytest

from tdectl_ros import cli
from tdectl_ros.anticipation_doc import run_anticipation
from tdectl_ros.bound import CasadiMissingError, load_bound


def test_quick_run_through_the_cli(tmp_path, capsys):
    pytest.importorskip('casadi')
    pytest.importorskip('matplotlib')
    out, doc = tmp_path / 'out', tmp_path / 'docs' / 'anticipation.md'
    rc = cli.main(['anticipation', '--quick', '--draws', '2', '--output', str(out),
                   '--doc', str(doc)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert f'wrote {doc}' in printed
    text = doc.read_text()
    for head in ('## Verdict', '## Method', '## The bound', '## Cases',
                 '## Bound, reactive laws and this law, case by case', '## Figures',
                 "## Ablation of the law's parts", '## Monte-Carlo robustness study',
                 '### Where the law is worse than `proposed`', '## How this file was made'):
        assert head in text
    assert 'QUICK RUN' in text and '2 draws (seed 0)' in text
    assert f'`tdectl anticipation --output {out} --quick --doc {doc} --draws 2`' in text
    # the figures the document links, relative to it, exist
    assert '](../out/paper.png)' in text
    pngs = sorted(p.name for p in out.glob('*.png'))
    assert pngs == ['monte_carlo.png', 'paper.png', 'step.png']
    # each case's bound summary is written and readable by `tdectl simulate --bound`
    summary = load_bound(out / 'bounds' / 'paper.yaml')
    assert summary.converged and summary.duration == 2.5


def test_missing_casadi_fails_before_the_study(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, 'casadi', None)      # `import casadi` raises ImportError
    with pytest.raises(CasadiMissingError, match=r'pip install "tdectl_ros\[bound\]"'):
        run_anticipation(tmp_path, quick=True, log=pytest.fail)     # nothing logged
    # the command prints it as one line and exits 2
    assert cli.main(['anticipation', '--quick', '--output', str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'tdectl_ros[bound]' in err[0]
    assert not list(tmp_path.glob('**/*.md'))
