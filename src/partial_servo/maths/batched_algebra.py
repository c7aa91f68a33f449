"""Small batched linear algebra shared by the multi-view estimator's modules (a leading batch
axis N everywhere; floats, or AutoDiffXd object arrays for Drake's linearisation)."""

import numpy as np
from pydrake.math import inv

from partial_servo.maths.scalar import is_autodiff, values_of


def solve(A, B):
    """A^-1 B for batches (N, k, k) and (N, k, l): numpy on floats (one image row, k = 1: a
    division), pydrake.math.inv on AutoDiffXd."""
    if is_autodiff(A) or is_autodiff(B):
        return np.stack([inv(np.asarray(A[i], dtype=object)) @ B[i] for i in range(len(A))])
    if A.shape[-1] == 1:  # a division; 0 where A is singular (the pseudo-inverse's answer)
        return np.divide(B, A, out=np.zeros(np.broadcast_shapes(A.shape, B.shape)), where=A != 0.0)
    try:
        return np.linalg.solve(A, B)
    except np.linalg.LinAlgError:  # a singular entry: its least-squares solution
        return np.linalg.pinv(A) @ B


def all_finite(a):
    """(N,) whether every entry of each batch element is finite."""
    values = values_of(a)
    return np.isfinite(values.reshape(values.shape[0], -1)).all(axis=1)


def matvec(M, v):
    """(N, i, j) @ (N, j) -> (N, i)."""
    return (M @ v[:, :, None])[:, :, 0]
