"""Weak-perspective image Jacobians, their null spaces, and the Jacobian controller step.

Sign convention: E = M - M_d, dP = -lam pinv(J) E (paper eq. 2). k = f / r [px/m].

- 2-D task (paper eq. 3): J = k (cos th, sin th), shape (1, 2). Null space: (-sin th, cos th).
- 3-D rod task (paper eq. 8), P = (X, Y, Z, alpha - alpha_d, beta - beta_d)::

      J = [[k c, 0, k s, 0, 0],
           [0,   k, 0,   0, 0],
           [0,   0, 0,   c, s]]          (c = cos th, s = sin th)

  Null space (2-D): (-s, 0, c, 0, 0) and (0, 0, 0, -s, c).
- The paper's printed eq. 9 (the pseudo-inverse) is garbled: its second column carries entries
  along the null space ((-r/f) sin th and (r/f) cos th). The rows of J are mutually orthogonal,
  so J J^T = diag(k^2, k^2, 1) and pinv(J) = J^T (J J^T)^-1 has columns
  (c/k, 0, s/k, 0, 0), (0, 1/k, 0, 0, 0), (0, 0, 0, c, s): all orthogonal to the null space.
  We never use the printed matrix; tests check the computed one against these properties.

The pseudo-inverse takes an explicit relative rank tolerance instead of numpy's default rcond.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.math import inv

from partial_servo.maths.gains import scaled_step
from partial_servo.maths.scalar import is_autodiff, values_of

DEFAULT_RANK_TOLERANCE = 1e-9


def weak_jacobian_2d(theta, k):
    """The paper's eq. 3. Args: theta (...) [rad], k = f/r [px/m]. Returns (..., 1, 2)."""
    row = np.stack([k * np.cos(theta), k * np.sin(theta)], axis=-1)
    return row[..., None, :]


def weak_jacobian_3d(theta, k):
    """The paper's eq. 8. Args: theta (...) [rad], k = f/r [px/m]. Returns (..., 3, 5)."""
    c, s = np.cos(theta), np.sin(theta)
    zero = 0.0 * c
    rows = [
        np.stack([k * c, zero, k * s, zero, zero], axis=-1),
        np.stack([zero, zero + k, zero, zero, zero], axis=-1),
        np.stack([zero, zero, zero, c, s], axis=-1),
    ]
    return np.stack(rows, axis=-2)


def weak_null_space_2d(theta):
    """Unit null-space basis of paper eq. 3, shape (..., 2, 1)."""
    return np.stack([-np.sin(theta), np.cos(theta)], axis=-1)[..., None]


def weak_null_space_3d(theta):
    """Orthonormal null-space basis of paper eq. 8, shape (..., 5, 2)."""
    c, s = np.cos(theta), np.sin(theta)
    zero = 0.0 * c
    columns = [np.stack([-s, zero, c, zero, zero], axis=-1), np.stack([zero, zero, zero, -s, c], axis=-1)]
    return np.stack(columns, axis=-1)


def numerical_rank(J, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """Number of singular values of J (m, n) above rank_tolerance * the largest one."""
    sigma = np.linalg.svd(values_of(J), compute_uv=False)
    if sigma.size == 0 or sigma[0] == 0.0:
        return 0
    return int(np.sum(sigma > rank_tolerance * sigma[0]))


def pinv(J, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """Moore-Penrose pseudo-inverse with an explicit relative rank tolerance.

    Singular values below ``rank_tolerance * sigma_max`` are treated as zero.

    Args:
        J: (..., m, n) float array, or an (m, n) AutoDiffXd array.

    Returns:
        (..., n, m). On AutoDiffXd, J must have full row or column rank at its values; then
        J^T (J J^T)^-1 or (J^T J)^-1 J^T is used so that derivatives propagate.
    """
    if is_autodiff(J):
        m, n = J.shape
        rank = numerical_rank(J, rank_tolerance)
        if rank == m:
            return J.T @ inv(J @ J.T)
        if rank == n:
            return inv(J.T @ J) @ J.T
        raise ValueError(f"pinv on AutoDiffXd needs full row or column rank; J is {m}x{n} of rank {rank}")
    J = np.asarray(J, dtype=float)
    if J.ndim > 2 and J.shape[-2] <= J.shape[-1]:
        return _batched_pinv_wide(J, rank_tolerance)
    return _svd_pinv(J, rank_tolerance)


def _svd_pinv(J, rank_tolerance):
    U, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    cutoff = rank_tolerance * np.max(sigma, axis=-1, keepdims=True)
    inverse_sigma = np.divide(1.0, sigma, out=np.zeros_like(sigma), where=sigma > cutoff)
    return np.swapaxes(Vt, -1, -2) @ (inverse_sigma[..., None] * np.swapaxes(U, -1, -2))


# Above this sigma_min / sigma_max the Gram-matrix route is as accurate as the SVD.
_WELL_CONDITIONED = 1e-6


def _batched_pinv_wide(J, rank_tolerance):
    """pinv of a batch of wide matrices (..., m, n), m <= n: J^T (J J^T)^-1 through a batched
    eigendecomposition of the small Gram matrix (several times faster than a batched SVD);
    entries that are ill-conditioned, or have a singular value at or below the rank tolerance,
    fall back to the SVD with the stated tolerance (so a batch drops the rows a single
    matrix's SVD drops)."""
    Jt = np.swapaxes(J, -1, -2)
    eigenvalues, Q = np.linalg.eigh(J @ Jt)
    largest = np.max(eigenvalues, axis=-1)
    smallest = np.min(eigenvalues, axis=-1)
    # The Gram route inverts every singular value: only where none is below the rank tolerance
    # (the eigenvalues are the squared singular values) and the Gram matrix is well conditioned.
    good = smallest > (max(_WELL_CONDITIONED, rank_tolerance) ** 2) * largest
    safe = np.where(good[..., None], eigenvalues, 1.0)
    result = Jt @ (Q @ (np.swapaxes(Q, -1, -2) / safe[..., :, None]))
    if not np.all(good):
        result[~good] = _svd_pinv(J[~good], rank_tolerance)
    return result


def controller_step(J, E, lam, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """The paper's eq. 2: the look-and-move step dP = -lam pinv(J) E.

    Args:
        J: (..., m, n) Jacobian; E: (..., m) image error; lam: gain in (0, 2), or an
            :class:`partial_servo.maths.gains.AdaptiveGain` (lam of max abs(pinv(J) E), ViSP's
            adaptive gain).

    Returns:
        (..., n) pose change.
    """
    return scaled_step(lam, (pinv(J, rank_tolerance) @ np.asarray(E)[..., None])[..., 0])


def observed_projector(J, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """pinv(J) J: the orthogonal projector onto J's row space (the observed pose directions)."""
    return pinv(J, rank_tolerance) @ J


@dataclass(frozen=True)
class ControllerParameters:
    """The Jacobian controller's law with its beliefs (paper eqs. 2, 4, 9).

    Args:
        task: the :class:`partial_servo.maths.tasks.Task` (sizes and weak-perspective Jacobian).
        lam: gain lambda (in (0, 2) for convergence).
        gain: None for the constant ``lam``, or an :class:`partial_servo.maths.gains.AdaptiveGain`
            (lam of max abs(pinv(J) E); ``lam`` is then unused).
        k: the controller's belief of the image scale f / r [px/m].
        rank_tolerance: relative singular-value cut-off of the pseudo-inverse.
        camera_count: number of views stacked in E and theta (1 for the moving camera, n for
            fixed cameras); E holds each view's error in turn.
    """

    task: object
    lam: float
    k: float
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE
    camera_count: int = 1
    gain: object = None

    @property
    def law_gain(self):
        """The gain :func:`controller_step` takes: ``lam``, or the adaptive ``gain``."""
        return self.lam if self.gain is None else self.gain

    def jacobian(self, theta, available=None):
        """J stacking J_weak(theta_i; k) of every available view i, shape (rows, p)."""
        if self.camera_count == 1 and available is None:
            return self.task.weak_jacobian(theta, self.k)
        theta = np.reshape(theta, (self.camera_count,))
        views = [i for i in range(self.camera_count) if available is None or available[i]]
        if not views:
            return np.zeros((0, self.task.pose_size))
        return np.concatenate([self.task.weak_jacobian(theta[i], self.k) for i in views], axis=0)

    def float_move(self, E, theta):
        """The one-view move on Python floats: :func:`partial_servo.maths.float_kernels.weak_move`
        with this law's k, lam and rank tolerance (the controllers' fast path; E a list, theta a
        float). Returns the move as a tuple."""
        from partial_servo.maths.float_kernels import weak_move

        if self.gain is None:
            return weak_move(self.task, E, theta, self.k, self.lam, self.rank_tolerance)
        # The adaptive gain of the unscaled step e1 = -(the step at lam = 1).
        unit = weak_move(self.task, E, theta, self.k, 1.0, self.rank_tolerance)
        lam = float(self.gain.value(max(abs(value) for value in unit)))
        return tuple(lam * value for value in unit)

    def move(self, E, theta, available=None):
        """dP = -lam pinv(J) E on the rows of the available views (paper eq. 2), shape (p,).

        With no view available the move is zero. For one view and ``available`` None this is
        the plain controller (and works on a batch of E (N, m) and theta (N,)).
        """
        if self.camera_count == 1 and available is None:
            return controller_step(self.jacobian(theta), E, self.law_gain, self.rank_tolerance)
        available = np.ones(self.camera_count, dtype=bool) if available is None else np.asarray(available)
        views = [i for i in range(self.camera_count) if available[i]]
        if not views:
            return np.zeros(self.task.pose_size)
        m = self.task.error_size
        E_views = np.concatenate([np.asarray(E)[i * m : (i + 1) * m] for i in views])
        return controller_step(self.jacobian(theta, available), E_views, self.law_gain, self.rank_tolerance)
