"""Theorem 1 of the paper (sec. 3.1) made checkable.

For a sequence of Jacobians J_1, J_2, ... and a block length N, partition the steps into
consecutive blocks {1..N}, {N+1..2N}, ...; the condition is that in every block the row spaces
of the Jacobians together span the whole pose space R^p. With lam in (0, 2) the pose then
converges. The *margin* of a block is the smallest singular value (the p-th) of the stacked
orthonormal bases of its row spaces: 0 when the block misses a direction, up to sqrt(N) when
the views cover all directions evenly. Row spaces, not rows, are stacked so that the margin does
not depend on the image scale f / r.

The check is linear in the run length: each step's row space is found once (one SVD of its
Jacobian), as its orthogonal projector P_j = B_j^T B_j (p x p); a block's margin is then
sqrt(lambda_min(sum of its P_j)) (the stacked bases' p-th singular value squared is the least
eigenvalue of their Gram matrix), so each block length N costs a batched sum and a batched
p x p eigenvalue problem per block, not an SVD of the stacked bases of every block for every N
(1.8 million SVDs for a 2,000-step run, before). :func:`block_margin` keeps the direct
definition; a test checks that both agree.
"""

import numpy as np

from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE

# A block whose margin is below this spans the pose space only numerically.
SPAN_TOLERANCE = 1e-6


def row_space_basis(J, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """Orthonormal basis (r, p) of J's row space; (0, p) for an empty or zero J."""
    J = np.atleast_2d(np.asarray(J, dtype=float))
    if J.size == 0:
        return np.zeros((0, J.shape[-1]))
    _, sigma, Vt = np.linalg.svd(J, full_matrices=False)
    if sigma[0] == 0.0:
        return np.zeros((0, J.shape[1]))
    return Vt[sigma > rank_tolerance * sigma[0]]


def block_margin(jacobians, pose_size):
    """Margin of one block: the pose_size-th singular value of its stacked row-space bases."""
    stacked = np.concatenate(
        [row_space_basis(J) if np.size(J) else np.zeros((0, pose_size)) for J in jacobians], axis=0
    )
    if stacked.shape[0] < pose_size:
        return 0.0
    return float(np.linalg.svd(stacked, compute_uv=False)[pose_size - 1])


def step_projectors(jacobians, pose_size):
    """(n, p, p): the orthogonal projector onto each step's row space (zero for no view)."""
    projectors = np.zeros((len(jacobians), pose_size, pose_size))
    for j, J in enumerate(jacobians):
        if np.size(J):
            B = row_space_basis(J)
            projectors[j] = B.T @ B
    return projectors


def _margins(projectors, block_length):
    """Margins of the complete blocks of the N-partition, from the step projectors."""
    count = projectors.shape[0] // block_length
    if count == 0:
        return np.array([])
    p = projectors.shape[-1]
    sums = projectors[: count * block_length].reshape(count, block_length, p, p).sum(axis=1)
    return np.sqrt(np.clip(np.linalg.eigvalsh(sums)[:, 0], 0.0, None))


def block_margins(jacobians, block_length, pose_size):
    """Margins of the complete blocks of the N-partition of ``jacobians``."""
    return _margins(step_projectors(jacobians, pose_size), block_length)


def spanning_block_length(jacobians, pose_size, max_block_length=None, tolerance=SPAN_TOLERANCE):
    """The smallest N for which every complete block of the N-partition spans R^p.

    Args:
        jacobians: sequence of (m_j, p) arrays ((0, p) for a step with no measurement).
        pose_size: p.
        max_block_length: the largest N tried (default: half the sequence, at least 1).

    Returns:
        (N or None, margins of that partition's blocks (array)).
    """
    count = len(jacobians)
    if max_block_length is None:
        max_block_length = max(1, count // 2)
    projectors = step_projectors(jacobians, pose_size)
    # No block can span before the projectors' running sum does: skip the N below that.
    total = np.cumsum(projectors, axis=0)
    ranks = np.linalg.eigvalsh(total)[:, 0] if count else np.array([])
    first = int(np.argmax(np.sqrt(np.clip(ranks, 0.0, None)) > tolerance)) + 1 if np.any(ranks > tolerance**2) else None
    if first is None:
        return None, np.array([])
    for N in range(first, min(max_block_length, count) + 1):
        margins = _margins(projectors, N)
        if margins.size and np.all(margins > tolerance):
            return N, margins
    return None, np.array([])


def theorem1_report(jacobians, pose_size):
    """Plain-JSON summary: block length, its smallest margin, the number of blocks."""
    N, margins = spanning_block_length(jacobians, pose_size)
    return {
        "holds": N is not None,
        "block_length": N,
        "min_margin": float(np.min(margins)) if margins.size else 0.0,
        "blocks": int(margins.size),
        "steps_checked": len(jacobians),
    }
