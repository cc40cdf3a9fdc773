"""
Packaging: what a pip install and a colcon-style install put where.

The project is copied to a temporary directory (so no build artefacts land in
the checkout and a stale ``build/`` cannot hide a packaging bug), a probe
configuration file is added to the copy, and the copy is built once per test
session into a wheel without build isolation (offline and fast).
"""

import ast
import configparser
import importlib.metadata
import os
from pathlib import Path
import py_compile
import shutil
import subprocess
import sys
import sysconfig
import venv
import xml.etree.ElementTree as ET

import pytest

import tdectl_ros

ROOT = Path(__file__).resolve().parent.parent
# executable: (module, function); the node executables go through the
# extras-checking wrappers of tdectl_ros/entry.py
EXECUTABLES = {
    'controller': ('tdectl_ros.entry', 'controller'),
    'sim_robot': ('tdectl_ros.entry', 'sim_robot'),
    'recorder': ('tdectl_ros.entry', 'recorder'),
    'player': ('tdectl_ros.entry', 'player'),
    'command_guard': ('tdectl_ros.entry', 'command_guard'),
    'tdectl': ('tdectl_ros.cli', 'main'),
}
PROBE = 'zz_packaging_probe.yaml'
_LAYOUTS = ('tdectl.foxglove.json', 'tdectl.plotjuggler.xml')
PROBE_TEXT = 'probe: 1.0\n'
COPIED = ['setup.py', 'setup.cfg', 'package.xml', 'MANIFEST.in', 'README.md',
          'resource', 'config', 'launch', 'tdectl_ros']


def _source_configs():
    return sorted(p.name for p in (ROOT / 'config').glob('*.yaml'))


def _run(cmd, **kwargs):
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=120, **kwargs)
    assert result.returncode == 0, (
        f'{cmd} failed ({result.returncode}):\n{result.stdout}\n{result.stderr}')
    return result


@pytest.fixture(scope='session')
def project_copy(tmp_path_factory):
    dest = tmp_path_factory.mktemp('project') / 'tdectl_ros_src'
    dest.mkdir()
    ignore = shutil.ignore_patterns('__pycache__', '*.pyc', '_config', '*.egg-info')
    for name in COPIED:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=ignore)
        elif src.is_file():
            shutil.copy2(src, dest / name)
    (dest / 'config').mkdir(exist_ok=True)
    (dest / 'config' / PROBE).write_text(PROBE_TEXT, encoding='utf-8')
    return dest


@pytest.fixture(scope='session')
def pip_prefix(project_copy, tmp_path_factory):
    """Build a wheel of the copy and install it into a fresh, empty venv."""
    base = tmp_path_factory.mktemp('pip')
    wheelhouse = base / 'wheels'
    _run([sys.executable, '-m', 'pip', 'wheel', '--no-deps', '--no-build-isolation',
          '--no-index', '-q', '-w', str(wheelhouse), str(project_copy)])
    wheels = list(wheelhouse.glob('tdectl_ros-*.whl'))
    assert len(wheels) == 1, wheels
    prefix = base / 'venv'
    venv.EnvBuilder(with_pip=False).create(prefix)
    python = prefix / 'bin' / 'python'
    _run([sys.executable, '-m', 'pip', '--python', str(python), 'install', '--no-deps',
          '--no-index', '-q', str(wheels[0])])
    return prefix


def _site_packages(prefix):
    paths = {'base': str(prefix), 'platbase': str(prefix)}
    return Path(sysconfig.get_path('purelib', vars=paths))


def test_pip_console_scripts(pip_prefix):
    for exe, (module, function) in EXECUTABLES.items():
        script = pip_prefix / 'bin' / exe
        assert script.is_file(), f'{exe} not installed in {pip_prefix / "bin"}'
        assert os.access(script, os.X_OK)
        assert f'from {module} import {function}' in script.read_text(encoding='utf-8')


def test_pip_node_scripts_without_extras_say_what_to_install(pip_prefix, tmp_path):
    # The venv has tdectl_ros only (no extras, not even numpy): each node
    # executable ends with one line naming the pip command, exit code 2.
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'ROS_DISTRO')}
    for exe, extras in (('controller', 'ros'), ('sim_robot', 'ros'), ('recorder', 'ros,bag'),
                        ('player', 'ros,bag')):
        out = subprocess.run([str(pip_prefix / 'bin' / exe)], capture_output=True, text=True,
                             timeout=60, cwd=tmp_path, env=env)
        assert out.returncode == 2, (exe, out.stdout, out.stderr)
        assert out.stderr.count('\n') == 1 and 'Traceback' not in out.stderr, out.stderr
        assert out.stderr.startswith(f'{exe}: error: ')
        assert f'pip install "tdectl_ros[{extras}]"' in out.stderr, out.stderr


def test_pip_data_files_under_prefix(pip_prefix):
    share = pip_prefix / 'share'
    marker = share / 'ament_index' / 'resource_index' / 'packages' / 'tdectl_ros'
    assert marker.is_file()
    xml = share / 'tdectl_ros' / 'package.xml'
    assert xml.read_bytes() == (ROOT / 'package.xml').read_bytes()
    launched = sorted(p.name for p in (share / 'tdectl_ros' / 'launch').glob('*.py'))
    assert launched == sorted(p.name for p in (ROOT / 'launch').glob('*.py'))
    shared = sorted(p.name for p in (share / 'tdectl_ros' / 'config').glob('*.yaml'))
    assert shared == sorted(_source_configs() + [PROBE])
    for name in _LAYOUTS:
        assert (share / 'tdectl_ros' / 'layouts' / name).read_bytes() == \
            (ROOT / 'tdectl_ros' / 'layouts' / name).read_bytes()


def test_pip_config_copied_into_package(pip_prefix):
    packaged = _site_packages(pip_prefix) / 'tdectl_ros' / '_config'
    assert sorted(p.name for p in packaged.glob('*.yaml')) == sorted(_source_configs() + [PROBE])
    for name in _source_configs():
        assert (packaged / name).read_bytes() == (ROOT / 'config' / name).read_bytes()
    assert (_site_packages(pip_prefix) / 'tdectl_ros' / 'py.typed').is_file()
    for name in _LAYOUTS:          # the Foxglove and PlotJuggler layouts
        assert (_site_packages(pip_prefix) / 'tdectl_ros' / 'layouts' / name).read_bytes() == \
            (ROOT / 'tdectl_ros' / 'layouts' / name).read_bytes()
    # the templates of docs/reproduction.md and docs/anticipation.md ship with their commands,
    # the executables' DDS discovery profile with the executables
    for template in (Path('tdectl_ros') / 'reproduce' / 'template.md',
                     Path('tdectl_ros') / 'anticipation_doc' / 'template.md',
                     Path('tdectl_ros') / 'ros' / 'fastdds_discovery.xml',
                     Path('tdectl_ros') / 'ros' / 'fastdds_loopback_udp.xml'):
        assert (_site_packages(pip_prefix) / template).read_bytes() == \
            (ROOT / template).read_bytes()


def test_pip_config_path_without_ament(pip_prefix, tmp_path):
    # Bare venv, no ament_index_python, run outside the checkout: fallback (3).
    code = ('import tdectl_ros.resources as r; '
            f'print(r.config_path({PROBE!r})); print(r.list_configs())')
    env = {k: v for k, v in os.environ.items()
           if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH')}
    out = _run([str(pip_prefix / 'bin' / 'python'), '-c', code], cwd=tmp_path, env=env)
    path_line, names_line = out.stdout.splitlines()
    path = Path(path_line)
    assert path.parent == _site_packages(pip_prefix) / 'tdectl_ros' / '_config'
    assert path.read_text(encoding='utf-8') == PROBE_TEXT
    assert PROBE in names_line


def test_pip_config_path_through_ament_index(pip_prefix, tmp_path):
    pytest.importorskip('ament_index_python', reason='extra "ros" not installed')
    # This interpreter has ament_index_python; point it at the pip prefix.
    code = f'import tdectl_ros.resources as r; print(r.config_path({PROBE!r}))'
    env = dict(os.environ, AMENT_PREFIX_PATH=str(pip_prefix),
               PYTHONPATH=str(_site_packages(pip_prefix)))
    out = _run([sys.executable, '-c', code], cwd=tmp_path, env=env)
    assert Path(out.stdout.strip()) == pip_prefix / 'share' / 'tdectl_ros' / 'config' / PROBE


def test_pip_metadata(pip_prefix):
    dists = list(_site_packages(pip_prefix).glob('tdectl_ros-*.dist-info'))
    assert len(dists) == 1
    dist = importlib.metadata.Distribution.at(dists[0])
    assert dist.version == _package_xml_version() == tdectl_ros.__version__
    scripts = {ep.name: ep.value for ep in dist.entry_points if ep.group == 'console_scripts'}
    assert scripts == {exe: f'{mod}:{fn}' for exe, (mod, fn) in EXECUTABLES.items()}
    requires = dist.requires or []
    core = sorted(r for r in requires if 'extra ==' not in r)
    assert [r.split('>')[0].split('=')[0].lower() for r in core] == ['numpy', 'pyyaml']
    assert set(dist.metadata.get_all('Provides-Extra')) >= {'ros', 'bag', 'plot', 'test', 'all'}


def test_colcon_style_install_puts_scripts_in_lib(project_copy, tmp_path):
    # What colcon's ament_python build does: setup.py install honouring setup.cfg.
    prefix = tmp_path / 'install'
    build = tmp_path / 'build'
    _run([sys.executable, 'setup.py', '-q', 'build', '--build-base', str(build),
          'install', '--prefix', str(prefix), '--record', str(tmp_path / 'record.txt'),
          '--single-version-externally-managed'], cwd=project_copy)
    for exe in EXECUTABLES:
        assert (prefix / 'lib' / 'tdectl_ros' / exe).is_file(), exe
    assert not (prefix / 'bin' / 'controller').exists()
    share = prefix / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'tdectl_ros').is_file()
    assert (share / 'tdectl_ros' / 'package.xml').is_file()
    assert (share / 'tdectl_ros' / 'config' / PROBE).is_file()
    for name in _LAYOUTS:
        assert (share / 'tdectl_ros' / 'layouts' / name).is_file(), name


def _package_xml():
    return ET.parse(ROOT / 'package.xml').getroot()


def _package_xml_version():
    return _package_xml().findtext('version')


def test_package_xml_fields():
    root = _package_xml()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == 'tdectl_ros'
    assert root.findtext('license') == 'Apache-2.0'
    assert root.find('export').findtext('build_type') == 'ament_python'
    assert _package_xml_version() == tdectl_ros.__version__
    setup_source = (ROOT / 'setup.py').read_text(encoding='utf-8')
    assert f"version='{_package_xml_version()}'" in setup_source


def _imported_top_level(directory):
    modules = set()
    for path in directory.rglob('*.py'):
        tree = ast.parse(path.read_text(encoding='utf-8'), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules.update(alias.name.split('.')[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                modules.add(node.module.split('.')[0])
    return modules


def test_exec_depends_cover_ros_imports():
    # rosdep keys for Python modules that are not ROS packages of the same name.
    rosdep_key = {'numpy': 'python3-numpy', 'yaml': 'python3-yaml',
                  'matplotlib': 'python3-matplotlib', 'rosbags': 'python3-rosbags-pip',
                  'mcap': 'python3-mcap-pip', 'mcap_ros2': 'python3-mcap-ros2-support-pip'}
    declared = {e.text for e in _package_xml().iter('exec_depend')}
    imported = _imported_top_level(ROOT / 'tdectl_ros' / 'ros')
    # omni_msgs is imported only when the guard relays into OmniFeedback (a package of
    # the Omni driver's workspace, no pip wheel); the guard says so when it is missing.
    optional = {'omni_msgs'}
    third_party = imported - set(sys.stdlib_module_names) - {'tdectl_ros'} - optional
    needed = {rosdep_key.get(m, m) for m in third_party}
    assert 'numpy' in imported  # convert.py; keeps this test from passing vacuously
    assert needed <= declared, f'imported but not in package.xml: {sorted(needed - declared)}'


def test_setup_cfg_colcon_sections():
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(ROOT / 'setup.cfg')
    assert cfg['develop']['script_dir'] == '$base/lib/tdectl_ros'
    assert cfg['install']['install_scripts'] == '$base/lib/tdectl_ros'
    assert cfg['flake8']['max-line-length'] == '99'


def test_launch_files_compile_and_name_declared_executables(tmp_path):
    launch_files = sorted((ROOT / 'launch').glob('*.launch.py'))
    assert launch_files
    for path in launch_files:
        py_compile.compile(str(path), cfile=str(tmp_path / (path.name + 'c')), doraise=True)
        tree = ast.parse(path.read_text(encoding='utf-8'))
        named = {kw.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
                 for kw in node.keywords
                 if kw.arg == 'executable' and isinstance(kw.value, ast.Constant)}
        assert named, f'{path.name} starts no executable'
        assert named <= set(EXECUTABLES), f'{path.name}: unknown {named - set(EXECUTABLES)}'


def test_launch_default_params_file_is_shipped():
    source = (ROOT / 'launch' / 'tdectl_sim.launch.py').read_text(encoding='utf-8')
    assert "'recommended.yaml'" in source
    assert (ROOT / 'config' / 'recommended.yaml').is_file(), (
        'launch/tdectl_sim.launch.py defaults to config/recommended.yaml, which does not exist')
