"""Validation of arrays at the public boundary of the core."""

from typing import Optional

import numpy as np
from numpy.typing import ArrayLike

from .errors import ShapeError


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
