"""Theorem 1 of the seed (sec. 3.1) made checkable.

For a sequence of Jacobians J_1, J_2, ... and a block length N, partition the steps into
consecutive blocks {1..N}, {N+1..2N}, ...; the condition is that in every block the row spaces
of the Jacobians together span the whole pose space R^p. With lam in (0, 2) the pose then
converges. The *margin* of a block is the smallest singular value (the p-th) of the stacked
orthonormal bases of its row spaces: 0 when the block misses a direction, up to sqrt(N) when
the views cover all directions evenly. Row spaces, not rows, are stacked so that the margin does
not depend on the image scale f / r.
"""

import numpy as np

from partial_servo.jacobians import DEFAULT_RANK_TOLERANCE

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
    stacked = np.concatenate([row_space_basis(J) if np.size(J) else np.zeros((0, pose_size))
                              for J in jacobians], axis=0)
    if stacked.shape[0] < pose_size:
        return 0.0
    return float(np.linalg.svd(stacked, compute_uv=False)[pose_size - 1])


def block_margins(jacobians, block_length, pose_size):
    """Margins of the complete blocks of the N-partition of ``jacobians``."""
    count = len(jacobians) // block_length
    return np.array([block_margin(jacobians[i * block_length:(i + 1) * block_length], pose_size)
                     for i in range(count)])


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
    for N in range(1, min(max_block_length, count) + 1):
        margins = block_margins(jacobians, N, pose_size)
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
