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

What a run's summary reports (:func:`run_report`): the check where Theorem 1 is the run's
theorem. A run that moved on the multi-view estimate (the estimating controller, once
confident) is not the paper's law: ``applies: false`` with the reason, and
:func:`estimator_facts` what the estimate did instead. A camera that is no view on the circle
(the free-flying IBVS camera) gets its Jacobians only at the poses it servos through: when none
of them has full rank, blocks of them span R^p only through the camera's own motion between
them (margins at the tolerance), and the pose along the common null space is not observed:
``holds: false, observable: false``.
"""

import numpy as np

from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE
from partial_servo.pipeline import controller_jacobians
from partial_servo.systems.estimating import ESTIMATE_LAW, PUSH_LAW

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
    return _spanning(step_projectors(jacobians, pose_size), max_block_length, tolerance)


def _spanning(projectors, max_block_length=None, tolerance=SPAN_TOLERANCE):
    """:func:`spanning_block_length` from the step projectors (n, p, p)."""
    count = len(projectors)
    if max_block_length is None:
        max_block_length = max(1, count // 2)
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
    """Plain-JSON summary: ``holds``, the block length N, its smallest margin, the number of
    blocks and of steps checked, the tolerance a margin must exceed, ``view_rank`` (the largest
    rank of one step's Jacobian) and, where it does not hold, the ``reason``."""
    projectors = step_projectors(jacobians, pose_size)
    N, margins = _spanning(projectors)
    count = len(jacobians)
    report = {
        "applies": True,
        "holds": N is not None,
        "block_length": N,
        "min_margin": float(np.min(margins)) if margins.size else 0.0,
        "margin_tolerance": SPAN_TOLERANCE,
        "blocks": int(margins.size),
        "steps_checked": count,
        "view_rank": int(np.rint(np.max(np.trace(projectors, axis1=1, axis2=2)))) if count else 0,
    }
    if N is None:
        report["reason"] = (
            f"no block length N up to {max(1, count // 2)} (half the {count} steps checked) makes every block "
            f"of N consecutive views span R^{pose_size} with a margin above {SPAN_TOLERANCE:g}"
        )
    return report


def move_counts(record):
    """{moves_by_paper_law, moves_on_estimate, insertion_pushes} of a run that logs its ``law``
    (the estimating controllers; :data:`partial_servo.systems.estimating.SEED_LAW` etc.), over its
    ``min(steps, logged)`` moves; None for a run without the log. The robot cell's insertion
    pushes are moves on the estimate too, made open loop."""
    if "law" not in record.extra:
        return None
    law = np.asarray(record.extra["law"])[: min(record.steps, record.step.size)]
    pushes = int(np.sum(law == PUSH_LAW))
    on_estimate = int(np.sum(law == ESTIMATE_LAW))
    counts = {"moves_by_paper_law": int(law.size) - on_estimate - pushes, "moves_on_estimate": on_estimate}
    if pushes:
        counts["insertion_pushes"] = pushes
    return counts


def run_report(record):
    """(Theorem 1's report of a run (summary.json's ``theorem1``), the margins of its blocks)
    (module docstring: where it does not apply, where the pose is not observable)."""
    counts = move_counts(record)
    if counts and counts["moves_by_paper_law"] < min(record.steps, record.step.size):
        moves = min(record.steps, record.step.size)
        on_estimate = moves - counts["moves_by_paper_law"]
        pushes = counts.get("insertion_pushes", 0)
        return {
            "applies": False,
            "reason": (
                f"the estimating controller made {on_estimate} of the run's {moves} moves on its estimate "
                "(dP = -lam_estimate P_hat"
                + (f"; {pushes} of them the insertion's open-loop pushes" if pushes else "")
                + "), not by the paper's law dP = -lam pinv(J) E that Theorem 1 is about "
                "(it covers a run whose estimate never became confident); the summary's estimator entry says "
                "what the estimate did"
            ),
            **counts,
        }, np.array([])
    scenario = record.scenario
    pose_size = scenario.task.maths.pose_size
    jacobians = controller_jacobians(record)
    report = theorem1_report(jacobians, pose_size)
    N = report["block_length"]
    margins = block_margins(jacobians, N, pose_size) if N else np.array([])
    if not scenario.camera_on_circle and report["view_rank"] < pose_size and report["steps_checked"]:
        spans = (
            f"; blocks of N = {N} span R^{pose_size} only through the camera's own motion between them "
            f"(margin {report['min_margin']:.3g}, against the tolerance {SPAN_TOLERANCE:g})"
            if N
            else ""
        )
        report.update(
            holds=False,
            observable=False,
            reason=(
                f"every Jacobian the controller was fed has rank at most {report['view_rank']} < {pose_size} (the "
                f"free camera's, at the poses it passed){spans}: no view observes the pose along their null space"
            ),
        )
    return report, margins


def estimator_facts(record):
    """What a run with the multi-view estimator logged of its estimate, as plain JSON (None for a
    run without it): the first step whose estimate was confident, the moves made on it and by
    the paper's law, the images the innovation test refused, the last covariance trace (in
    squared stop tolerances) and the last estimate's error P_hat - P (pose units)."""
    extra = record.extra
    if "confident" not in extra:
        return None
    last = min(record.steps, record.step.size - 1)
    confident = np.asarray(extra["confident"], dtype=bool)
    facts = {"first_confident_step": int(np.argmax(confident)) if np.any(confident) else None}
    facts.update(move_counts(record) or {})
    if "consistent" in extra:
        facts["inconsistent_images"] = int(np.sum(~np.asarray(extra["consistent"], dtype=bool)[: last + 1]))
    if "covariance_trace" in extra:
        facts["final_covariance_trace"] = float(extra["covariance_trace"][last])
    labels = record.scenario.task.maths.pose_labels
    if all(f"Phat_{label}" in extra for label in labels):
        estimate = np.array([extra[f"Phat_{label}"][last] for label in labels], dtype=float)
        facts["final_estimate_error"] = (estimate - record.pose_error[last]).tolist()
    return facts
