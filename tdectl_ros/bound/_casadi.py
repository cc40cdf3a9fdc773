"""Lazy import of CasADi, the optional dependency of :mod:`tdectl_ros.bound`."""

from types import ModuleType

__all__ = ['CasadiMissingError', 'INSTALL_HINT', 'require_casadi']

#: The one line shown when CasADi is missing.
INSTALL_HINT = 'CasADi is not installed; install it with: pip install "tdectl_ros[bound]"'


class CasadiMissingError(ImportError):
    """CasADi (with its bundled IPOPT) is needed and cannot be imported."""


def require_casadi() -> ModuleType:
    """Import and return :mod:`casadi`, or raise :class:`CasadiMissingError`."""
    try:
        import casadi
    except ImportError as err:
        raise CasadiMissingError(INSTALL_HINT) from err
    return casadi
