"""Shape and value checks at the public functions, in the style of pytransform3d's
``check_matrix``: each returns its input as a float array, or raises a ValueError that names the
argument, the expected shape and the shape given.

Programming errors, not user errors: the command line never lets a bad shape through, so these
messages are for someone calling wscli from Python.
"""

from __future__ import annotations

import numpy as np

#: Largest |R^T R - I| and |det R - 1| of a matrix accepted as a rotation.
ROTATION_TOLERANCE = 1e-6


def _floats(x, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected an array of numbers, got {type(x).__name__}"
                         ) from None
    return a


def check_batch(x, name: str, width: int) -> np.ndarray:
    """(N, width) floats from an (N, width) or (width,) array (one sample)."""
    a = _floats(x, name)
    if a.ndim == 1:
        a = a[None]
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{name}: expected shape (N, {width}) or ({width},), got shape "
                         f"{np.shape(x)}")
    return a


def check_vectors(x, name: str, width: int = 3) -> np.ndarray:
    """(..., width) floats."""
    a = _floats(x, name)
    if a.ndim < 1 or a.shape[-1] != width:
        raise ValueError(f"{name}: expected shape (..., {width}), got shape {np.shape(x)}")
    return a


def check_point(x, name: str) -> np.ndarray:
    """(3,) finite floats."""
    a = _floats(x, name)
    if a.shape != (3,):
        raise ValueError(f"{name}: expected shape (3,), got shape {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite values, got {a.tolist()}")
    return a


def check_matrices(x, name: str) -> np.ndarray:
    """(..., 3, 3) floats (any 3 x 3 matrices: no rotation check)."""
    a = _floats(x, name)
    if a.ndim < 2 or a.shape[-2:] != (3, 3):
        raise ValueError(f"{name}: expected shape (..., 3, 3), got shape {np.shape(x)}")
    return a


def check_rotations(x, name: str, allow_nan: bool = False) -> np.ndarray:
    """(..., 3, 3) rotation matrices: orthonormal with determinant +1 to ROTATION_TOLERANCE.
    With ``allow_nan``, matrices that are all NaN (samples that did not assemble) pass."""
    a = check_matrices(x, name)
    nan = np.isnan(a).any(axis=(-2, -1))
    if nan.any() and not (allow_nan and np.isnan(a[nan]).all()):
        raise ValueError(f"{name}: expected rotation matrices, got NaN entries")
    b = a[~nan] if nan.any() else a
    if b.size:
        gram = np.abs(np.swapaxes(b, -1, -2) @ b - np.eye(3)).max()
        # The 3 x 3 determinant by cofactors of the first row: LAPACK's LU per matrix is 5
        # times slower.
        det = (b[..., 0, 0] * (b[..., 1, 1] * b[..., 2, 2] - b[..., 1, 2] * b[..., 2, 1])
               - b[..., 0, 1] * (b[..., 1, 0] * b[..., 2, 2] - b[..., 1, 2] * b[..., 2, 0])
               + b[..., 0, 2] * (b[..., 1, 0] * b[..., 2, 1] - b[..., 1, 1] * b[..., 2, 0]))
        det = np.abs(det - 1.0).max()
        if not (gram <= ROTATION_TOLERANCE and det <= ROTATION_TOLERANCE):
            raise ValueError(f"{name}: expected rotation matrices (orthonormal, det +1), got "
                             f"|R^T R - I| up to {gram:.2g} and |det R - 1| up to {det:.2g}")
    return a
