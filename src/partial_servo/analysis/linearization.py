"""Linearisation of the look-and-move loop with Drake's own tools.

Two routes, which agree where both apply (tested):

- ``Linearize`` / ``FirstOrderTaylorApproximation`` of the fixed-camera closed loop
  (:func:`partial_servo.diagrams.kinematic.build_fixed_camera_diagram`), whose only state is the
  robot's pose: a difference-equation system with one discrete group. At the goal it is an
  equilibrium and

      A(theta) = I - lam pinv(J_weak(theta)) J_meas(theta),

  J_meas the derivative of the true measurement (J_weak, or J_pers for a perspective camera).
- the one-period map of any diagram of several stateful systems (robot, turntable, policy
  memory): ``ToAutoDiffXd()``, seed every discrete group with ``InitializeAutoDiff``, take
  ``EvalUniquePeriodicDiscreteUpdate`` and read the gradient (:func:`one_period_jacobian`).
"""

import numpy as np
from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff
from pydrake.systems.framework import InputPortSelection
from pydrake.systems.primitives import FirstOrderTaylorApproximation, Linearize

from partial_servo.diagrams.kinematic import build_fixed_camera_diagram, set_fixed_camera_angle
from partial_servo.scenario import registry


class LinearizationError(ValueError):
    """The operating point cannot be linearised (a clear message, never a SystemExit)."""


def _discrete_blocks(diagram, context):
    """[(system, subcontext, size)] of every subsystem with discrete state, in diagram order."""
    blocks = []
    for system in diagram.GetSystems():
        sub = system.GetMyContextFromRoot(context)
        if sub.num_discrete_state_groups() > 0:
            blocks.append((system, sub.get_discrete_state_vector().size()))
    return blocks


def one_period_jacobian(diagram, context):
    """Jacobian d x_{j+1} / d x_j of one period of ``diagram`` at ``context`` (AD route).

    The state x stacks every subsystem's discrete state in the order of
    ``diagram.GetSystems()``; the returned ``blocks`` names them.

    Returns:
        (jacobian (n, n), x_next (n,), blocks [(system name, slice)]).
    """
    diagram_ad = diagram.ToAutoDiffXd()
    context_ad = diagram_ad.CreateDefaultContext()
    context_ad.SetTimeStateAndParametersFrom(context)
    blocks = _discrete_blocks(diagram, context)
    x = np.concatenate(
        [system.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector() for system, _ in blocks]
    )
    seeded = InitializeAutoDiff(x)[:, 0]
    names, offset = [], 0
    systems_ad = {system.get_name(): system for system in diagram_ad.GetSystems()}
    for system, size in blocks:
        sub = systems_ad[system.get_name()].GetMyMutableContextFromRoot(context_ad)
        sub.SetDiscreteState(seeded[offset : offset + size])
        names.append((system.get_name(), slice(offset, offset + size)))
        offset += size
    updated = diagram_ad.EvalUniquePeriodicDiscreteUpdate(context_ad)
    next_values = []
    for system, _size in blocks:
        index = _group_index(diagram, system)
        next_values.append(updated.get_vector(index).CopyToVector())
    next_values = np.concatenate(next_values)
    return ExtractGradient(next_values), ExtractValue(next_values)[:, 0], names


def one_period_map(diagram, context, x):
    """The stacked discrete state after one period of ``diagram`` from the stacked state ``x``
    (float; same order as :func:`one_period_jacobian`). For checks by finite differences."""
    scratch = context.Clone()
    offset, blocks = 0, _discrete_blocks(diagram, context)
    for system, size in blocks:
        system.GetMyMutableContextFromRoot(scratch).SetDiscreteState(np.asarray(x[offset : offset + size]))
        offset += size
    updated = diagram.EvalUniquePeriodicDiscreteUpdate(scratch)
    return np.concatenate([updated.get_vector(_group_index(diagram, system)).CopyToVector() for system, _ in blocks])


def stacked_state(diagram, context):
    """The stacked discrete state of ``diagram`` at ``context`` (the order of
    :func:`one_period_jacobian`)."""
    return np.concatenate(
        [
            system.GetMyContextFromRoot(context).get_discrete_state_vector().CopyToVector()
            for system, _ in _discrete_blocks(diagram, context)
        ]
    )


def _group_index(diagram, system):
    """Index of ``system``'s (single) discrete group among the diagram's groups."""
    index = 0
    for other in diagram.GetSystems():
        if other is system or other.get_name() == system.get_name():
            return index
        index += other.CreateDefaultContext().num_discrete_state_groups()
    raise KeyError(system.get_name())


class FixedCameraLinearizer:
    """Linearises the fixed-camera closed loop of a scenario at any camera angle.

    Args:
        scenario: a PointTask or RodTask scenario (its controller.lam and calibration are
            those of the loop; any lam > 0 is accepted here, see
            ``variant(..., check_gain=False)``, so that the analysis can cross lam = 2). Its
            controller is the paper's, or a user's registered one
            (:func:`partial_servo.diagrams.kinematic.fixed_camera_controller`): Drake's
            ``Linearize`` differentiates through it, so a user's controller must convert to
            AutoDiffXd (a ``TemplateSystem`` on float and AutoDiffXd) and keep no state of its
            own (the robot's pose is the loop's one state); else a LinearizationError says which.
    """

    def __init__(self, scenario):
        self.scenario = scenario
        self.built = build_fixed_camera_diagram(scenario, scenario.camera.theta0)
        self.diagram = self.built.diagram
        self.context = self.diagram.CreateDefaultContext()
        self.robot = self.built.systems["robot"]
        controller = self.built.systems["controller"]
        name = f"controller {scenario.controller.name!r} ({type(controller).__name__})"
        if not self.diagram.IsDifferenceEquationSystem()[0]:
            raise LinearizationError(
                f"the fixed-camera diagram is not a difference-equation system (one discrete state, the robot's "
                f"pose): {name} has {controller.num_discrete_state_groups()} discrete state groups and "
                f"{controller.num_continuous_states()} continuous states of its own"
            )
        if (
            registry.controllers()[scenario.controller.name].system is not None
            and controller.ToAutoDiffXdMaybe() is None
        ):
            raise LinearizationError(
                f"{name} does not convert to AutoDiffXd, which Drake's Linearize needs: define it as a "
                f"TemplateSystem on (float, AutoDiffXd) with _construct and _construct_copy "
                f"(docs/YOUR_OWN_CONTROLLER.md)"
            )

    def _set(self, theta, pose_error):
        set_fixed_camera_angle(self.built, self.context, self.scenario, theta)
        q = self.scenario.task.goal_pose() + (0.0 if pose_error is None else np.asarray(pose_error, float))
        self.robot.GetMyMutableContextFromRoot(self.context).SetDiscreteState(q)
        _, valid = self.measure(theta, q)
        if not valid:
            raise LinearizationError(f"the pose is not measurable from this camera ({self.scenario.task.unmeasurable})")

    def measure(self, theta, q):
        measurement = self.built.systems["measurement"]
        sub = measurement.GetMyContextFromRoot(self.context)
        return (
            measurement.GetOutputPort("image_error").Eval(sub),
            measurement.GetOutputPort("valid").Eval(sub)[0] > 0.5,
        )

    def A(self, theta, pose_error=None):
        """The one-step map's Jacobian A (p, p) at camera angle theta.

        At the goal (``pose_error`` None or zero) with Drake's ``Linearize`` (an equilibrium);
        elsewhere with ``FirstOrderTaylorApproximation`` (the affine map's A).
        """
        self._set(theta, pose_error)
        at_goal = pose_error is None or not np.any(pose_error)
        if at_goal:
            linear = Linearize(
                self.diagram,
                self.context,
                input_port_index=InputPortSelection.kNoInput,
                output_port_index=self.diagram.GetOutputPort("pose").get_index(),
            )
        else:
            linear = FirstOrderTaylorApproximation(
                self.diagram,
                self.context,
                input_port_index=InputPortSelection.kNoInput,
                output_port_index=self.diagram.GetOutputPort("pose").get_index(),
            )
        return np.array(linear.A())

    def A_autodiff(self, theta, pose_error=None):
        """The same Jacobian by the AD route (:func:`one_period_jacobian`)."""
        self._set(theta, pose_error)
        jacobian, _, _ = one_period_jacobian(self.diagram, self.context)
        return jacobian
