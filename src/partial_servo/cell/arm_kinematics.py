"""The arm's rod pose as the paper's 5-D task, its Jacobian, and damped-least-squares IK.

Task s(q) = (p (3), alpha, beta): p the rod's lower (far) end (the tool's tip frame K) in the
task frame T, and the rod's upward direction written (alpha, 1, beta) in T (paper Fig. 6). Its
Jacobian comes from Drake's ``CalcJacobianTranslationalVelocity`` (the tip) and
``CalcJacobianSpatialVelocity`` (the rod's angular velocity w; the direction d changes as w x d).
The arm has n joints (any n >= 5; ``task.station.arm``); the 5-D task leaves n - 5 free
directions: the rod's spin about its own axis and, on a 7-joint arm, the elbow's self-motion.
Damped least squares leaves them alone (the minimum-norm step), unless the joint-limit avoidance
(:class:`JointLimitAvoidance`) uses them. For the 6-joint arm's straight tool (task.tool_tilt 0:
the rod along the last joint's axis, its end on it) the spin is that joint alone, whose column
of J is zero; for a tilted tool it moves the wrist's other joints too.

Why a hand-written damped-least-squares solver rather than Drake's
``DoDifferentialInverseKinematics``: the task Jacobian here is 5 x n and of full row rank (only the
*image* Jacobian is rank-deficient, and it never reaches the IK), so Drake's task-Jacobian
overload would solve these moves too. What it would not give is a *position* solve: it returns
one joint-velocity step for one time step, whereas each look-and-move step asks for the joint
positions that put the rod exactly at s(q_d) + dP (a few Newton iterations on the task error,
with joint limits and a residual test). DLS does that in a dozen lines, leaves the free
direction (the rod's spin) alone through the minimum-norm step, and reports why it failed.

The IK runs in the controller's *believed* task frame (a yaw calibration error of the
base-to-table direction rotates it about the vertical axis); moves are relative, so the frame's
origin does not matter.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from partial_servo.maths.frames import R_WT
from partial_servo.maths.redundancy import classical_projector, joint_limit_depths, joint_limit_motion


@dataclass(frozen=True)
class JointLimitAvoidance:
    """The IK's secondary task (task.joint_limits): in the null space of the whole 5-D rod-pose
    task (P = I - J+ J), the step that undoes ``gain`` of each joint's depth d inside the outer
    ``activation`` fraction of its range, and the primary step's push deeper, as far as that
    null space can (:func:`partial_servo.maths.redundancy.joint_limit_motion`). The null space
    is the rod's spin about its own axis (and a 7-joint arm's elbow); for the 6-joint arm's
    straight tool (task.tool_tilt 0) that spin is its last joint alone, which no other joint's
    limit can use."""

    activation: float = 0.1
    gain: float = 0.5
    settled: float = 1e-6  # [rad]: the projected secondary step counted as done


@dataclass
class IkResult:
    q: np.ndarray
    success: bool
    reason: str
    iterations: int
    residual: float


class ArmKinematics:
    """Rod-pose kinematics of the cell's arm, on a scratch context of the plant.

    Args:
        plant: a finalised MultibodyPlant of the cell (the controller's own, or the station's).
        models: its :class:`partial_servo.cell.cell_models.CellModels` (the arm's joints, in the
            command's order; the tool's tip frame K and axis).
        p_WT: origin of the task frame in W (the pipe top) [m].
        yaw_error: rotation [rad] of the believed task frame about the vertical axis.
        avoidance: None, or the :class:`JointLimitAvoidance` every :meth:`solve` adds in the
            task's null space.
    """

    def __init__(self, plant, models, p_WT, yaw_error=0.0, avoidance=None):
        self.plant = plant
        self.avoidance = avoidance
        self.models = models
        self.context = plant.CreateDefaultContext()  # scratch: kinematics only, holds no state
        # The tool's body frame R (the flange's, turned by task.tool_tilt): the tip K and the
        # axis are fixed in it (p_RK, the axis in R), so the kinematics run on R's frame.
        X_RK = models.tip_frame.GetFixedPoseInBodyFrame()
        self.rod_frame = models.tip_frame.body().body_frame()
        self.tip_R = np.array(X_RK.translation())
        self.axis_R = X_RK.rotation().matrix() @ models.tool_axis
        self.set_yaw_error(yaw_error)
        self.p_WT = np.asarray(p_WT, dtype=float)
        joints = models.joints
        self.joint_names = tuple(j.name() for j in joints)
        self.size = len(joints)
        self.position_indices = np.array([j.position_start() for j in joints])
        self.velocity_indices = np.array([j.velocity_start() for j in joints])
        self.lower = np.array([j.position_lower_limits()[0] for j in joints])
        self.upper = np.array([j.position_upper_limits()[0] for j in joints])

    def set_yaw_error(self, yaw_error):
        """Turn the believed task frame by ``yaw_error`` [rad] about the vertical axis (from the
        true one, :data:`partial_servo.maths.frames.R_WT`): R_z(yaw_error) R_WT (a diagram reused for another trial's
        calibration: :mod:`partial_servo.cell.retarget`)."""
        c, s = np.cos(yaw_error), np.sin(yaw_error)
        R_yaw = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self.R_WT = R_yaw @ R_WT

    def _set(self, q_arm):
        q = self.plant.GetPositions(self.context)
        q[self.position_indices] = q_arm
        self.plant.SetPositions(self.context, q)

    def tip_and_axis_W(self, q_arm):
        """(p_W of the rod's far end, unit rod axis near end->tip in W)."""
        self._set(q_arm)
        return self._tip_and_axis_W()

    def _tip_and_axis_W(self):
        X_WR = self.plant.CalcRelativeTransform(self.context, self.plant.world_frame(), self.rod_frame)
        return X_WR @ self.tip_R, X_WR.rotation().matrix() @ self.axis_R

    def _task(self, tip_W, axis_W):
        p_T = self.R_WT.T @ (tip_W - self.p_WT)
        up_T = self.R_WT.T @ (-axis_W)
        if up_T[1] <= 1e-6:
            raise ValueError("the rod does not point downwards: (alpha, 1, beta) is undefined")
        return np.array([p_T[0], p_T[1], p_T[2], up_T[0] / up_T[1], up_T[2] / up_T[1]])

    def task(self, q_arm):
        """s(q) = (p_T (3), alpha, beta) in the believed task frame."""
        return self._task(*self.tip_and_axis_W(q_arm))

    def task_jacobian(self, q_arm):
        """d s / d q_arm (5, n)."""
        return self.task_and_jacobian(q_arm)[1]

    def task_and_jacobian(self, q_arm):
        """(s(q) (5,), d s / d q_arm (5, n)) from one kinematics evaluation at q_arm."""
        self._set(q_arm)
        tip_W, axis_W = self._tip_and_axis_W()
        return self._task(tip_W, axis_W), self._jacobian(axis_W)

    def _jacobian(self, axis_W):
        """d s / d q_arm at the scratch context's positions (rod axis ``axis_W`` there)."""
        world = self.plant.world_frame()
        # One spatial velocity Jacobian of the tip point: angular (3 rows, the same for every
        # point of the rod) over the tip's translational velocity (3 rows).
        J = self.plant.CalcJacobianSpatialVelocity(
            self.context, JacobianWrtVariable.kV, self.rod_frame, self.tip_R, world, world
        )[:, self.velocity_indices]
        J_w, J_v = J[:3], J[3:]
        up_W = -axis_W
        (w0, w1, w2), (u0, u1, u2) = J_w, up_W  # w x d for each joint (3, n); np.cross costs more
        d_up_W = np.array([w1 * u2 - w2 * u1, w2 * u0 - w0 * u2, w0 * u1 - w1 * u0])
        up_T = self.R_WT.T @ up_W
        d_up_T = self.R_WT.T @ d_up_W
        d_alpha = (d_up_T[0] * up_T[1] - up_T[0] * d_up_T[1]) / up_T[1] ** 2
        d_beta = (d_up_T[2] * up_T[1] - up_T[2] * d_up_T[1]) / up_T[1] ** 2
        return np.vstack([self.R_WT.T @ J_v, d_alpha, d_beta])

    def avoidance_step(self, q, Js, primary):
        """The joint-limit avoidance's secondary step g(q) (n,) in the null space of the
        (row-scaled) task Jacobian Js (5, n) at q, cancelling the part of the ``primary`` step
        (n,) that drives a joint deeper towards its limit; None where there is none (no
        avoidance, or every joint outside its activation zones: g = 0)."""
        if self.avoidance is None:
            return None
        avoidance = self.avoidance
        if not np.any(joint_limit_depths(q, self.lower, self.upper, avoidance.activation)):
            return None
        P = classical_projector(Js)
        return joint_limit_motion(q, self.lower, self.upper, P, avoidance.activation, avoidance.gain, primary=primary)

    def solve(self, q_seed, target, damping=1e-3, tolerance=1e-7, max_iterations=50, max_step=0.2, avoid=True):
        """Damped least squares IK to the task target (5,) from q_seed (n,).

        Each iteration: dq = J^T (J J^T + damping^2 I)^-1 (target - s(q)), plus, with the
        joint-limit avoidance, its secondary step (I - J+ J) g(q) in the task's null space (the
        rod's spin: the target is unchanged by it to first order); at most ``max_step`` rad per
        joint; joints are clamped to their limits. Done when the task's residual is under
        ``tolerance`` and the secondary step under the avoidance's ``settled`` (or, with the
        residual under tolerance, after ``max_iterations``). ``avoid=False`` solves without the
        avoidance (the minimum-norm steps alone).

        Returns:
            :class:`IkResult` (success False with a reason: "joint limit" (a joint held at its
            limit stopped the solve: no progress, or still clamped at the last iteration), "not
            converged", "singular" or a kinematic reason; q is then the initial guess).
        """
        q = np.array(q_seed, dtype=float)
        target = np.asarray(target, dtype=float)
        scale = np.array([1.0, 1.0, 1.0, 0.1, 0.1])  # metres against slope units (0.1 m ~ 1)
        residual, reached = np.inf, None
        for iteration in range(1, max_iterations + 1):
            self._set(q)
            tip_W, axis_W = self._tip_and_axis_W()
            try:
                error = target - self._task(tip_W, axis_W)
            except ValueError as problem:
                return IkResult(np.array(q_seed, float), False, str(problem), iteration, residual)
            residual = float(np.linalg.norm(error / scale))
            avoiding = avoid and self.avoidance is not None
            if residual < tolerance and not avoiding:
                return IkResult(q, True, "", iteration, residual)
            Js = self._jacobian(axis_W) / scale[:, None]  # at q: the context is still set there
            dq = Js.T @ np.linalg.solve(Js @ Js.T + damping**2 * np.eye(5), error / scale)
            if avoiding:
                secondary = self.avoidance_step(q, Js, dq)
                if residual < tolerance:  # done once the secondary step has settled too
                    if secondary is None or np.max(np.abs(secondary)) < self.avoidance.settled:
                        return IkResult(q, True, "", iteration, residual)
                    reached = (q, residual)
                if secondary is not None:
                    dq = dq + secondary
            dq = dq * min(1.0, max_step / max(np.max(np.abs(dq)), 1e-12))
            q_next = np.clip(q + dq, self.lower, self.upper)
            clamped = bool(np.any(q_next != q + dq))
            if clamped and np.linalg.norm(q_next - q) < 1e-9:
                return IkResult(np.array(q_seed, float), False, "joint limit", iteration, residual)
            q = q_next
        if reached is not None:  # the task reached; the secondary step still moving
            return IkResult(reached[0], True, "", max_iterations, reached[1])
        # Not converged with a joint held at its limit by the last step: the limit stopped it.
        reason = "joint limit" if clamped else "not converged"
        return IkResult(np.array(q_seed, float), False, reason, max_iterations, residual)
