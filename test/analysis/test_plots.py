"""The one figure writer: pyplot on Agg, save_figure, plot_runs."""

import numpy as np
import pytest

from tdectl_ros.analysis import plots
from tdectl_ros.analysis.report import Series

PNG = b'\x89PNG\r\n\x1a\n'


@pytest.fixture
def series():
    t = np.arange(50) * 0.01
    q = np.stack([np.sin(t), np.cos(t)], axis=1)
    return Series(t=t, joints=('a', 'b'), q=q, qd=np.zeros_like(q), yd=q + 0.01,
                  tau_cmd=q * 2.0, u=q, saturated=np.zeros_like(q, dtype=bool),
                  extra={'D_hat': q * 0.1, 'theta_hat': np.full_like(q, np.nan)})


def test_save_figure_writes_and_closes(tmp_path):
    pytest.importorskip('matplotlib', reason='extra "plot" not installed')
    plt = plots.pyplot()
    fig, ax = plt.subplots()
    ax.plot([0.0, 1.0], [0.0, 1.0])
    path = plots.save_figure(fig, tmp_path / 'x.png', 50)
    assert path.read_bytes().startswith(PNG)
    assert not plt.fignum_exists(fig.number)


def test_plot_runs_one_file_per_figure(series, tmp_path):
    pytest.importorskip('matplotlib', reason='extra "plot" not installed')
    limits = (np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    files = plots.plot_runs([('run', series)], tmp_path, limits=limits)
    assert [f.name for f in files] == [name for name, _, _ in plots.FIGURES]
    assert all(f.read_bytes().startswith(PNG) for f in files)
    other = Series(**{**vars(series), 'joints': ('x',)})
    with pytest.raises(ValueError, match='joints'):
        plots.plot_runs([('run', series), ('other', other)], tmp_path)


def test_require_matplotlib_names_the_extra(monkeypatch):
    import importlib.util
    monkeypatch.setattr(importlib.util, 'find_spec', lambda name, *a, **k: None)
    with pytest.raises(plots.MatplotlibMissing, match='tdectl_ros.plot.') as err:
        plots.require_matplotlib()
    assert isinstance(err.value, ValueError) and isinstance(err.value, ImportError)
