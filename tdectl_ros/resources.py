"""
Locate the configuration files shipped with tdectl_ros.

The same YAML files are reachable in three layouts, searched in this order:

1. a ROS install (colcon, apt, or a pip venv with ``AMENT_PREFIX_PATH`` set):
   ``<share>/tdectl_ros/config`` found through ``ament_index_python``;
2. a source checkout: ``<repo>/config`` next to the ``tdectl_ros`` package;
3. a plain pip install: ``tdectl_ros/_config`` inside the installed package
   (copied there by ``setup.py`` at build time).

Only the standard library is needed; ``ament_index_python`` is used when it is
importable.
"""

from pathlib import Path

__all__ = ['PACKAGE', 'config_dirs', 'config_path', 'list_configs', 'resolve_config']

PACKAGE = 'tdectl_ros'
_PACKAGE_DIR = Path(__file__).resolve().parent


def _ament_config_dir() -> Path | None:
    """
    Return ``share/tdectl_ros/config`` from the ament index, or None.

    None when ``ament_index_python`` is missing or the package is not
    registered under any prefix of ``AMENT_PREFIX_PATH``.
    """
    try:
        from ament_index_python.packages import get_package_share_directory
        from ament_index_python.packages import PackageNotFoundError
    except ImportError:
        return None
    try:
        share = get_package_share_directory(PACKAGE)
    except (PackageNotFoundError, LookupError, ValueError, OSError):
        # LookupError: ament_index_python without AMENT_PREFIX_PATH set.
        return None
    return Path(share) / 'config'


def config_dirs() -> list[Path]:
    """
    List the existing configuration directories, in search order.

    Returns
    -------
    list of pathlib.Path
        Existing directories among: the ament share directory, the source
        tree's ``config/``, the installed package's ``_config/``.

    """
    candidates = [
        _ament_config_dir(),
        _PACKAGE_DIR.parent / 'config',
        _PACKAGE_DIR / '_config',
    ]
    dirs: list[Path] = []
    for candidate in candidates:
        if candidate is not None and candidate.is_dir() and candidate not in dirs:
            dirs.append(candidate)
    return dirs


def config_path(name: str) -> Path:
    """
    Return the path of a shipped configuration file.

    Parameters
    ----------
    name : str
        File name, with or without the ``.yaml`` suffix (``'recommended'``
        and ``'recommended.yaml'`` are the same file). No directories.

    Returns
    -------
    pathlib.Path
        The first match in the directories of :func:`config_dirs`.

    Raises
    ------
    ValueError
        If ``name`` is empty or contains a path separator.
    FileNotFoundError
        If no searched directory holds the file; the message lists the
        directories searched and the files available.

    """
    if not name or Path(name).name != name or name in ('.', '..'):
        raise ValueError(
            f'config name must be a bare file name such as "recommended.yaml", got {name!r}')
    filename = name if name.endswith(('.yaml', '.yml')) else name + '.yaml'
    dirs = config_dirs()
    for directory in dirs:
        candidate = directory / filename
        if candidate.is_file():
            return candidate
    searched = ', '.join(str(d) for d in dirs) or 'no configuration directory exists'
    available = ', '.join(list_configs()) or 'none'
    raise FileNotFoundError(
        f'configuration file {filename!r} not found; searched: {searched}; '
        f'available: {available}')


def list_configs() -> list[str]:
    """
    List the names of the available configuration files.

    Returns
    -------
    list of str
        Sorted, unique file names (with suffix) over all of
        :func:`config_dirs`.

    """
    names: set[str] = set()
    for directory in config_dirs():
        names.update(
            p.name for p in directory.iterdir()
            if p.is_file() and p.suffix in ('.yaml', '.yml'))
    return sorted(names)


def resolve_config(name: str) -> Path:
    """
    Return the file a ``--config NAME_OR_PATH`` names: an existing file, or a shipped config.

    One rule for every command: a name that exists is that file; a bare name
    (no directory part) is looked up among the shipped configs; anything else
    is a missing file.

    Raises
    ------
    FileNotFoundError
        With the path that does not exist, or the shipped configs available.
    ValueError
        If ``name`` is empty.

    """
    if not name:
        raise ValueError('config: expected a parameter file or the name of a shipped config, '
                         'got ""')
    path = Path(name)
    if path.exists():
        return path
    if path.name != name or name in ('.', '..'):
        raise FileNotFoundError(f'{name}: no such parameter file (shipped configs are named by '
                                f"their bare file name: {', '.join(list_configs()) or 'none'})")
    return config_path(name)
