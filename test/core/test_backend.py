"""Backend selection: what runs, what it reports, the fallback without numba, compilation."""

import numpy as np
from oracles import build_oracle
import pytest

from tdectl_ros.core import backend, build_controller, Config, Plant, simulate, simulate_batch
from tdectl_ros.core.build import build_disturbance, build_model
from tdectl_ros.core.errors import ConfigError
from tdectl_ros.core.laws import get_law, law_names


LAWS = law_names()

HAVE_NUMBA = backend.numba_module() is not None
needs_numba = pytest.mark.skipif(not HAVE_NUMBA, reason='numba is not installed')


@pytest.fixture
def no_numba(monkeypatch):
    """Make numba look unavailable, as on an install without the ``fast`` extra."""
    monkeypatch.setattr(backend, 'numba_module', lambda: None)


def test_resolution_rules(no_numba):
    assert backend.resolve_backend('auto') == 'python'
    assert backend.resolve_backend('auto', batch=True) == 'python'
    assert backend.resolve_backend('python', batch=True) == 'python'
    with pytest.raises(ConfigError, match=r'pip install "tdectl_ros\[fast\]"'):
        backend.resolve_backend('numba')
    with pytest.raises(ConfigError, match='no scalar kernel'):
        backend.resolve_backend('python', has_kernel=False)
    # the numpy reference is the tests' oracle (core.oracle), not a backend of the product
    for name in ('gpu', 'numpy'):
        with pytest.raises(ConfigError, match='backend: expected one of'):
            backend.resolve_backend(name)


def test_environment_variable_disables_numba(monkeypatch):
    monkeypatch.setenv('TDECTL_NUMBA', '0')
    assert backend.numba_module() is None
    assert build_controller(Config()).backend == 'python'


@pytest.mark.parametrize('law', LAWS)
def test_every_law_reports_the_path_it_takes(recommended, law, no_numba):
    cfg = recommended.with_params({'law': law, 'options.gravity_compensation': True})
    assert build_controller(cfg).backend == 'python'
    assert build_controller(cfg, batch=[cfg, cfg]).backend == 'python'


@needs_numba
@pytest.mark.parametrize('law', LAWS)
def test_with_numba_every_law_runs_compiled(recommended, law):
    cfg = recommended.with_params({'law': law, 'options.gravity_compensation': True})
    assert build_controller(cfg).backend == 'numba'
    assert build_controller(cfg, backend='python').backend == 'python'
    assert build_controller(cfg, batch=[cfg, cfg]).backend == 'numba'


def test_the_node_configuration_runs_on_a_kernel(recommended):
    # The controller node calls build_controller(config) on its configuration.
    assert build_controller(recommended).backend == ('numba' if HAVE_NUMBA else 'python')


def test_a_model_without_kernel_is_refused_by_a_law_and_integrated_by_numpy(
        recommended, linear_plant):
    # A law that needs the model runs its kernel, so the model needs a kernel vector; the
    # simulated plant integrates any RobotModel (numpy, when it has none).
    cfg = recommended.with_params({'law': 'model_backstepping'})
    with pytest.raises(ConfigError, match=r'no kernel vector \(LinearPlant\)'):
        build_controller(cfg, model=linear_plant([0.3, 0.05]))
    plant = Plant(linear_plant([0.3, 0.05]), cfg.torque_limits, build_disturbance(cfg), 1e-3)
    assert plant.backend == 'numpy'
    # a law that does not need the model runs on its kernel around that plant
    r = simulate(recommended.with_params({'simulation.duration': 0.05}),
                 model=linear_plant([0.3, 0.05]), backend='python')
    assert np.all(np.isfinite(r.q))


def test_plant_reports_its_backend(recommended, no_numba):
    args = (build_model(recommended), recommended.torque_limits,
            build_disturbance(recommended), 1e-3)
    assert Plant(*args).backend == 'python'
    assert Plant(*args, backend='numpy').backend == 'numpy'


def test_python_fallback_gives_the_numbers_of_the_numba_path(recommended, monkeypatch):
    cfg = recommended.with_params({'simulation.duration': 0.5})
    reference = simulate(cfg, controller=build_oracle(cfg))
    compiled = simulate(cfg) if HAVE_NUMBA else None
    monkeypatch.setattr(backend, 'numba_module', lambda: None)
    fallback = simulate(cfg)
    assert build_controller(cfg).backend == 'python'
    for r in [compiled] if compiled is not None else []:
        # the same kernels: the same numbers, bit for bit
        for a, b in ((r.q, fallback.q), (r.u, fallback.u), (r.tau_cmd, fallback.tau_cmd)):
            np.testing.assert_array_equal(a, b)
    # and both are the reference implementation's numbers to rounding
    np.testing.assert_allclose(fallback.q, reference.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fallback.u, reference.u, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(fallback.saturated, reference.saturated)


def test_batch_without_numba_runs_the_python_kernels_and_matches(recommended, no_numba):
    # The members' law steps run on the CPython kernels, the plant on numpy (vectorised
    # over the batch); the single runs integrate the plant on the kernels too, which
    # agree with numpy's to rounding.
    configs = [recommended.with_params({'gains.k2': [k, k]}) for k in (10.0, 30.0)]
    batch = simulate_batch(configs, duration=0.2)
    assert build_controller(configs[0], batch=configs).backend == 'python'
    for b, cfg in enumerate(configs):
        np.testing.assert_allclose(batch.q[:, b], simulate(cfg, duration=0.2).q, rtol=0,
                                   atol=1e-12)


@needs_numba
def test_warm_up_compiles_once_and_steps_never_compile(recommended):
    seconds = backend.warm_up()
    assert seconds >= 0.0
    k = backend.numba_kernels()
    laws = {get_law(law).kernel.step for law in LAWS}
    entry = (k.checked_step, k.batch_step, k.plant_step, k.closed_loop, k.batch_loop,
             *(backend.numba_law(step).dispatcher for step in laws),
             *(backend.numba_step(step) for step in laws))
    before = [len(f.signatures) for f in entry]
    assert before == [1] * len(entry)          # compiled for one explicit signature each
    ctrl = build_controller(recommended)
    assert ctrl.warm_up() >= 0.0
    ctrl.reset(0.0, [0.5, 0.5])
    for j in range(3):
        ctrl.step(2 * j * 1e-3, np.array([0.5, 0.5]), [0.0, 0.0], [0.1, 0.2])
        ctrl.step_arrays((2 * j + 1) * 1e-3, [0.5, 0.5], None, [0.0, 0.0], [0.0, 0.0],
                         [0.0, 0.0])
    simulate(recommended, duration=0.01)
    assert [len(f.signatures) for f in entry] == before
    assert backend.warm_up('python') == 0.0


def test_warm_up_without_numba_costs_nothing(no_numba):
    assert backend.warm_up() == 0.0
    assert build_controller(Config()).warm_up() == 0.0


def test_the_compile_child_imports_this_package_whatever_the_working_directory(
        tmp_path, monkeypatch):
    # python -m puts the working directory first on sys.path: the child must compile
    # and mark this package's kernels, not those of a tdectl_ros lying there
    import threading
    from tdectl_ros.core.backend import BackgroundCompile, numba_module
    if numba_module() is None:
        pytest.skip('numba not installed')
    decoy = tmp_path / 'tdectl_ros'
    decoy.mkdir()
    (decoy / '__init__.py').write_text('raise SystemExit(7)\n')
    monkeypatch.chdir(tmp_path)
    done, said = threading.Event(), []
    compile_ = BackgroundCompile(groups=('step',),
                                 on_cached=lambda s, c: (said.append('cached'), done.set()),
                                 on_error=lambda m: (said.append(m), done.set()))
    compile_.start()
    assert done.wait(300.0)            # a cold compile with a busy core: ~100 s
    assert said == ['cached']
