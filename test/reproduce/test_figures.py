"""The figures of the reproduction, written through analysis.plots."""

import pytest

from tdectl_ros.reproduce import write_figures
from tdectl_ros.reproduce.figures import FIGURE_NAMES

PNG = b'\x89PNG\r\n\x1a\n'


def test_write_figures(quick_study, tmp_path):
    pytest.importorskip('matplotlib', reason='extra "plot" not installed')
    paths = write_figures(quick_study, tmp_path, dpi=40)
    expected = [tmp_path / f'case{c}' / f'{n}.png' for c in (1, 2) for n in FIGURE_NAMES]
    expected += [tmp_path / 'torque_demand.png', tmp_path / 'lemma1.png']
    assert paths == expected
    for p in paths:
        data = p.read_bytes()
        assert data.startswith(PNG) and len(data) > 2000, p
