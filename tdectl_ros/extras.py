"""
Optional dependencies ("extras") and the one-line message when one is missing.

A plain ``pip install tdectl_ros`` brings numpy and PyYAML only: enough for
``tdectl simulate``, ``check-gains`` and ``params``.  The rest comes in
extras (``setup.py``'s ``extras_require``) or, in a colcon workspace, as
ROS packages.  :data:`EXTRAS` says which modules each extra provides;
:func:`require` imports them and raises :class:`MissingExtraError`, whose
text is one line naming the install command, when one cannot be imported.
Entry points call it before they import anything that needs the extra
(:mod:`tdectl_ros.entry`, the ``tdectl`` subcommands), so a missing module is
never a traceback.

Only the standard library is imported here.
"""

from dataclasses import dataclass
import importlib
import os
from typing import Dict, Sequence, Tuple, Union

__all__ = ['EXTRAS', 'Extra', 'MissingExtraError', 'install_hint', 'missing', 'require']


@dataclass(frozen=True)
class Extra:
    """
    One extra: the modules it provides and how to install them outside pip.

    ``system`` maps a module to its package in a ROS installation (``{distro}``
    is replaced by ``$ROS_DISTRO``, default ``jazzy``); a module missing from
    it is installed with pip there too.
    """

    name: str
    description: str
    modules: Tuple[str, ...]
    system: Dict[str, str]


def _ros(module: str) -> str:
    return 'ros-{distro}-' + module.replace('_', '-')


_ROS_MODULES = ('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'std_srvs',
                'rosgraph_msgs', 'diagnostic_msgs', 'geometry_msgs')

#: The extras of ``setup.py``, by name.
EXTRAS: Dict[str, Extra] = {
    'ros': Extra('ros', 'the ROS 2 Python packages', _ROS_MODULES,
                 {m: _ros(m) for m in _ROS_MODULES}),
    'bag': Extra('bag', 'the bag libraries', ('rosbags', 'mcap'), {}),
    'plot': Extra('plot', 'matplotlib', ('matplotlib',),
                  {'matplotlib': 'python3-matplotlib'}),
    'bound': Extra('bound', 'CasADi (with its bundled IPOPT)', ('casadi',), {}),
    'tune': Extra('tune', 'the CMA-ES optimiser (cmaes)', ('cmaes',), {}),
    'scale': Extra('scale', 'Dask (dask[distributed])', ('dask', 'distributed'), {}),
}


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message says how to install it."""


def missing(extra: str) -> Dict[str, str]:
    """
    Return ``{module: reason}`` for the modules of ``extra`` that do not import.

    The modules are imported (not only looked up): a module that is found
    but fails to load, e.g. rclpy without its shared libraries, counts as
    missing too, with the import error as the reason.
    """
    try:
        spec = EXTRAS[extra]
    except KeyError:
        raise ValueError(f'unknown extra {extra!r} (expected one of '
                         f'{", ".join(EXTRAS)})') from None
    out: Dict[str, str] = {}
    for module in spec.modules:
        try:
            importlib.import_module(module)
        except ImportError as err:
            out[module] = str(err) or type(err).__name__
    return out


def _in_ros_environment() -> bool:
    """Whether a ROS installation is sourced (colcon workspace or apt packages)."""
    return bool(os.environ.get('ROS_DISTRO')) and bool(os.environ.get('AMENT_PREFIX_PATH'))


def install_hint(extras: Sequence[str], modules: Sequence[str]) -> str:
    """
    Return how to install ``modules`` (of ``extras``): the pip command, and the system packages.

    In a sourced ROS environment the ROS packages come first (``sudo apt
    install ros-jazzy-...``), then the pip command; elsewhere the pip command
    alone.
    """
    pip = f'pip install "tdectl_ros[{",".join(extras)}]"'
    if not _in_ros_environment():
        return pip
    distro = os.environ.get('ROS_DISTRO') or 'jazzy'
    system = {name: spec for extra in extras for name, spec in EXTRAS[extra].system.items()}
    apt = [system[m].format(distro=distro) for m in modules if m in system]
    rest = [m for m in modules if m not in system]
    parts = []
    if apt:
        parts.append(f'sudo apt install {" ".join(apt)} (or rosdep install --from-paths src '
                     f'--ignore-src in the workspace)')
    if rest:
        parts.append(f'pip install {" ".join(rest)}')
    return '; '.join(parts) + f'; with pip alone: {pip}'


def require(extras: Union[str, Sequence[str]], for_what: str) -> None:
    """
    Import the modules of ``extras``; raise :class:`MissingExtraError` if any is missing.

    Parameters
    ----------
    extras:
        One extra name or several (``'ros'``, ``('ros', 'bag')``).
    for_what:
        What needs them, for the message (``'the controller node'``).

    Raises
    ------
    MissingExtraError
        With a one-line message: what is missing, why, and the install
        command (``pip install "tdectl_ros[ros,bag]"``, plus the ROS packages
        in a sourced ROS environment).

    """
    names = (extras,) if isinstance(extras, str) else tuple(extras)
    absent: Dict[str, Dict[str, str]] = {}
    for name in names:
        gone = missing(name)
        if gone:
            absent[name] = gone
    if not absent:
        return
    modules = [m for gone in absent.values() for m in gone]
    first = next(iter(next(iter(absent.values())).values()))
    descriptions = [EXTRAS[e].description for e in absent]
    what = descriptions[-1] if len(descriptions) == 1 else \
        ', '.join(descriptions[:-1]) + ' and ' + descriptions[-1]
    raise MissingExtraError(f'{for_what} needs {what}, not installed (missing: '
                            f'{", ".join(modules)}; {first}); install with: '
                            f'{install_hint(list(absent), modules)}')
