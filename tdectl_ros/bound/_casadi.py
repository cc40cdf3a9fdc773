"""Lazy import of CasADi, the optional dependency of :mod:`tdectl_ros.bound` (extra ``bound``)."""

from types import ModuleType

from ..extras import MissingExtraError, require

__all__ = ['CasadiMissingError', 'require_casadi']


class CasadiMissingError(MissingExtraError):
    """CasADi (with its bundled IPOPT) is needed and cannot be imported."""


def require_casadi() -> ModuleType:
    """
    Import and return :mod:`casadi`.

    Raises
    ------
    CasadiMissingError
        With the one-line message of :func:`tdectl_ros.extras.require`
        (``pip install "tdectl_ros[bound]"``).

    """
    try:
        require('bound', 'the physical-limit bound')
    except MissingExtraError as err:
        raise CasadiMissingError(' '.join(str(err).split())) from err
    import casadi
    return casadi
