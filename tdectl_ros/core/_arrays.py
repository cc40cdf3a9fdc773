"""Validation of arrays at the public boundary of the core."""

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from .errors import ShapeError

_F64 = np.dtype(np.float64)


def as_vector(value: ArrayLike, n: int, name: str, *, allow_batch: bool = False,
              finite: bool = True) -> np.ndarray:
    """
    Return ``value`` as a float array of shape ``(n,)`` (or ``(N, n)``).

    Raises
    ------
    ShapeError
        If the shape is not ``(n,)`` (or ``(N, n)`` when ``allow_batch``) or,
        with ``finite``, an entry is NaN or infinite.

    """
    if type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,):
        # the real-time path (a joint vector as the loop passes it): the same checks,
        # without numpy's reduction machinery (a few microseconds a call)
        if finite and not all(map(math.isfinite, value.tolist())):
            raise ShapeError(f'{name}: expected finite values, got {value.tolist()}')
        return value
    arr = np.asarray(value, dtype=float)
    ok = arr.shape == (n,) or (allow_batch and arr.ndim == 2 and arr.shape[1] == n)
    if not ok:
        expected = f'({n},)' + (f' or (N, {n})' if allow_batch else '')
        raise ShapeError(f'{name}: expected shape {expected}, got {arr.shape}')
    if finite and not np.all(np.isfinite(arr)):
        raise ShapeError(f'{name}: expected finite values, got {arr.tolist()}')
    return arr


def optional_vector(value: Optional[ArrayLike], n: int, name: str, *,
                    allow_batch: bool = False) -> Optional[np.ndarray]:
    """Like :func:`as_vector`, but ``None`` stays ``None``."""
    if value is None:
        return None
    return as_vector(value, n, name, allow_batch=allow_batch)
