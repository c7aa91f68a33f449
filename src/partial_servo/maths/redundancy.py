"""A secondary task in the null space of the primary one (the redundancy framework), with the
classical projector and Marey & Chaumette's large projection operator, and joint-limit
avoidance as such a task.

The law (Liegeois 1977; Siciliano & Slotine 1991; ViSP's ``vpServo::secondaryTask``)::

    dq = -lam J+ e + P g                                                        (R1)

J (m, n) the *whole* primary task's Jacobian, e (m,) its error, g (n,) the secondary motion and P
a projector that keeps g from disturbing e:

- **classical**, P_e = I - J+ J: the orthogonal projector onto J's null space. J P_e = 0, so
  de = J dq = -lam J J+ e exactly, whatever g: the primary error is unchanged to first order by
  the secondary motion. It is empty when J has full column rank (no freedom is left).
- **large** (Marey & Chaumette, ICRA 2010), for the *norm* of the error only (P_n, the
  norm's projector)::

      P_n = I - (J^T e e^T J) / (e^T J J^T e)                                 (R2)

  the projector onto the complement of the one direction J^T e: d norm(e)^2 / dt = 2 e^T J dq, so a
  secondary motion with e^T J P g = 0 leaves norm(e) unchanged to first order while e itself may
  turn. It has rank n - 1 whatever J's rank (so it frees directions the classical projector
  cannot), but it is undefined at e = 0 and ill-conditioned near it; hence the switch
  (ViSP's ``computeProjectionOperators``)::

      P = s(norm(e)) P_n + (1 - s(norm(e))) P_e,
      s = 0 below e0, 1 above e1, 1 / (1 + exp(-12 (norm(e) - e0) / (e1 - e0) + 6)) between  (R3)

  with ViSP's e0 = 0.1 and e1 = 0.7 (norm(e) the Euclidean norm).

**Which null space.** With partial information the null space of one view's image Jacobian is
*not* free: it holds exactly the part of the pose error that this view cannot see and later views
must still reduce. Theorem 1's convergence rests on each step being a relaxed projection onto
the current view's hyperplane set, the move lying in J's row space; a secondary motion in J's
null space would add, at every step, motion along the very directions the next views measure,
and the relaxed-projection argument (each step moves the point closer to every solution) no
longer holds. So a secondary task may only use the null space of the *whole* task: the robot's
redundant joints (the cell's arm has 6 joints for its 5-D rod pose: the rod's spin about its own
axis changes no image of any view), or the IBVS task's own null space when every view's features
are in e. :func:`secondary_task_step` therefore takes the whole task's J; the paper's controllers
never call it with a one-view image Jacobian.

Joint-limit avoidance: :func:`joint_limit_gradient` is the secondary motion g = -grad h(q) of a
cost that is zero away from the limits and grows as a joint nears one (Liegeois's gradient
projection, with activation zones as in Chaumette & Marchand 2001 and ViSP's rho);
:func:`joint_limit_motion` is the Gauss-Newton step of the same cost inside the null space, which
the cell's IK uses (the gradient's projection can be small where the null space moves a joint
only weakly, and then converges slowly).
"""

import numpy as np

from partial_servo.maths.jacobians import DEFAULT_RANK_TOLERANCE, pinv

# The secondary task's projectors.
PROJECTORS = ("classical", "large")
# ViSP's switch between the large and the classical projector (computeProjectionOperators).
LARGE_PROJECTOR_SWITCH = (0.1, 0.7)


def classical_projector(J, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """P_e = I - J+ J (n, n): the orthogonal projector onto J's (m, n) null space."""
    J = np.asarray(J, dtype=float)
    return np.eye(J.shape[1]) - pinv(J, rank_tolerance) @ J


def large_projector(J, e):
    """P_n = I - J^T e e^T J / (e^T J J^T e) (n, n) (R2); raises ValueError where J^T e = 0
    (the operator is undefined there: use :func:`switched_projector`)."""
    J, e = np.asarray(J, dtype=float), np.asarray(e, dtype=float)
    direction = J.T @ e
    norm_squared = float(direction @ direction)
    if not norm_squared > 0.0:
        raise ValueError("the large projection operator is undefined where J^T e = 0")
    return np.eye(J.shape[1]) - np.outer(direction, direction) / norm_squared


def projector_switch(error_norm, switch=LARGE_PROJECTOR_SWITCH):
    """s(norm(e)) of (R3): 0 below e0, 1 above e1, a sigmoid between (ViSP's values by default)."""
    e0, e1 = switch
    if error_norm > e1:
        return 1.0
    if error_norm < e0:
        return 0.0
    return 1.0 / (1.0 + np.exp(-12.0 * (error_norm - e0) / (e1 - e0) + 6.0))


def switched_projector(J, e, switch=LARGE_PROJECTOR_SWITCH, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """P = s P_n + (1 - s) P_e (R3): the large projector far from the goal, the classical one
    near it."""
    J, e = np.asarray(J, dtype=float), np.asarray(e, dtype=float)
    s = projector_switch(float(np.linalg.norm(e)), switch)
    classical = classical_projector(J, rank_tolerance)
    if s == 0.0:
        return classical
    return s * large_projector(J, e) + (1.0 - s) * classical


def projector(J, e, kind="classical", switch=LARGE_PROJECTOR_SWITCH, rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """The projector of ``kind`` (PROJECTORS): ``classical`` P_e, or ``large`` (the switched P)."""
    if kind == "classical":
        return classical_projector(J, rank_tolerance)
    if kind == "large":
        return switched_projector(J, e, switch, rank_tolerance)
    raise ValueError(f"unknown projector {kind!r}; expected one of {', '.join(PROJECTORS)}")


def secondary_task_step(J, e, lam, g, kind="classical", rank_tolerance=DEFAULT_RANK_TOLERANCE):
    """dq = -lam J+ e + P g (R1) for the whole task's J (m, n), error e (m,), gain lam and
    secondary motion g (n,); P of ``kind``. Returns (n,)."""
    J, e, g = np.asarray(J, dtype=float), np.asarray(e, dtype=float), np.asarray(g, dtype=float)
    if g.shape != (J.shape[1],):
        raise ValueError(f"the secondary motion g must have {J.shape[1]} entries (J's columns); got shape {g.shape}")
    return -lam * (pinv(J, rank_tolerance) @ e) + projector(J, e, kind, rank_tolerance=rank_tolerance) @ g


def joint_limit_margins(q, lower, upper):
    """(n,) each joint's distance to its nearer limit [rad] (negative beyond a limit)."""
    q = np.asarray(q, dtype=float)
    return np.minimum(q - np.asarray(lower, dtype=float), np.asarray(upper, dtype=float) - q)


def joint_limit_gradient(q, lower, upper, activation=0.1):
    """The joint-limit avoidance's secondary motion g = -grad h (n,) [rad] of the cost

        h(q) = 1/2 sum_i d_i^2,  d_i = how deep q_i is inside its activation zone,

    the zones being the outer ``activation`` fraction of each range upper_i - lower_i at either
    end (ViSP's rho). g = -d is exactly zero where every joint is outside its zones, so the
    primary task's motion is untouched away from the limits; inside, g_i pushes joint i back
    towards its zone's edge (away from the nearer limit) by the depth it is in.
    """
    return -joint_limit_depths(q, lower, upper, activation)


def joint_limit_depths(q, lower, upper, activation=0.1):
    """(n,) how deep each joint is inside its activation zone [rad]: q_i - the zone's edge
    (positive in the upper zone, negative in the lower one), 0 outside both."""
    q = np.asarray(q, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    span = upper - lower
    low_edge, high_edge = lower + activation * span, upper - activation * span
    return np.where(q > high_edge, q - high_edge, np.where(q < low_edge, q - low_edge, 0.0))


def joint_limit_motion(q, lower, upper, P, activation=0.1, gain=0.5, damping=0.05, primary=None):
    """The joint-limit avoidance's secondary motion in the null space of projector P (n, n):

        g = A^T (A A^T + damping^2 I)^-1 r,    A = S P,    r = -gain d_a - p_a

    d_a the depths of the joints inside their zones (:func:`joint_limit_depths`), S (a, n) the rows
    of I that select them, p_a the part of the primary step ``primary`` (n,) that drives them
    deeper (0 where it moves them out, or with no primary step). This is the two-task priority
    (Nakamura; Siciliano & Slotine) for the task "each active joint's depth falls by ``gain`` of
    itself", damped, in the manner of ViSP's ``secondaryTaskJointLimitAvoidance``, which also
    cancels the primary's motion towards a limit: it undoes that where the null space can move the
    joint and moves it little where it can barely do so (the damping). g lies in P's range
    (A^T = P S^T), so P g = g and the law (R1) holds with this g. Zero where no joint is in a zone.
    """
    depth = joint_limit_depths(q, lower, upper, activation)
    active = depth != 0.0
    if not np.any(active):
        return np.zeros_like(depth)
    rate = -gain * depth[active]
    if primary is not None:
        drive = np.asarray(primary, dtype=float)[active]
        rate = rate - np.where(drive * depth[active] > 0.0, drive, 0.0)
    A = np.asarray(P, dtype=float)[active]
    return A.T @ np.linalg.solve(A @ A.T + damping**2 * np.eye(A.shape[0]), rate)


__all__ = [
    "LARGE_PROJECTOR_SWITCH",
    "PROJECTORS",
    "classical_projector",
    "joint_limit_depths",
    "joint_limit_gradient",
    "joint_limit_margins",
    "joint_limit_motion",
    "large_projector",
    "projector",
    "projector_switch",
    "secondary_task_step",
    "switched_projector",
]
