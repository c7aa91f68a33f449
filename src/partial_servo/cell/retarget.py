"""A built cell reused for another trial of a campaign: its per-trial numbers set anew, no rebuild.

A cell's build costs more than a tenth of a trial (docs/PERFORMANCE.md, "The floor"), nearly all
of it Drake's own work: parsing the models into two plants, registering the pipe's pieces,
finalising, the scene graph's first context, the renderer's clone. A campaign's trials of one
variant differ only in the numbers it draws, and the cell campaigns draw the same five
(the cell's ``TaskKind.resettable``, in :mod:`partial_servo.scenario.tasks.cell`).
:func:`retarget_cell` sets those of a new scenario in a diagram built for another, where they
live:

- ``task.p0`` and ``camera.theta0``: the start joints, solved as a build solves them (on the
  controller's own plant, :func:`partial_servo.cell.diagram.start_configuration`) and checked as
  a build checks them (in the camera's view; not inside another body), become the station
  plant's default positions and the turntable's default angle, which
  ``Diagram.SetDefaultContext`` puts in the simulation's context;
- ``calibration.r_error`` and ``f_error``: the believed k of the controller's, the camera
  policy's and the estimator's parameters (the estimator's model, its tolerance weights), and
  the force-guided insertion's expected contact (the hover's height over k);
- ``calibration.base_to_table_error``: the believed task frame's yaw
  (:meth:`partial_servo.cell.arm_kinematics.ArmKinematics.set_yaw_error`), shared by the
  controller's systems;
- the outcome's hooks (:class:`partial_servo.cell.outcome.CellStop`, ``rows``), made for the new
  scenario; and the wrist sensor's tool constants, which a build computes at the plant's default
  positions (they agree to round-off only between starts).

Every check runs before anything is changed: a refused draw (ScenarioError) leaves the diagram
as it was. A diagram whose controller holds a system this module does not know is not
retargeted (:func:`retarget_cell` returns False; the caller builds anew). The trajectories are
those of a new build, bit for bit (tests/test_retarget.py).

The caller vouches that the new scenario differs from the built one only in those keys:
:class:`partial_servo.pipeline.DiagramReuse` (the campaign's trial processes key it by the base
scenario and the overrides other than these).
"""

import dataclasses
import math

import numpy as np

from partial_servo.cell.compliance import ForceGuidedInsertion
from partial_servo.cell.controller import base_distance
from partial_servo.cell.diagram import (
    cell_rows,
    check_start_free,
    check_start_in_view,
    start_configuration,
    start_kinematics,
)
from partial_servo.cell.estimating import CellEstimatingController, cell_estimator_model
from partial_servo.cell.force_sensing import ToolContactWrench
from partial_servo.cell.outcome import CellStop
from partial_servo.cell.systems import ArmMotion, CrossingPointMeasurement, TableCommand


def _loop_classes():
    from partial_servo.systems.camera_policy import CameraPolicy_
    from partial_servo.systems.estimating import ActiveCameraPolicy_, MultiViewEstimator_
    from partial_servo.systems.jacobian_controller import JacobianController_

    return MultiViewEstimator_[float], ActiveCameraPolicy_[float], CameraPolicy_[float], JacobianController_[float]


def retarget_cell(built, scenario):
    """Set ``scenario``'s resettable numbers in ``built`` (a cell's
    :class:`partial_servo.diagrams.loop.BuiltDiagram`; see the module's docstring). Returns
    True, or False where the diagram's controller holds a system this cannot retarget (nothing
    changed). ScenarioError (nothing changed) for a start a build would refuse."""
    estimator_class, active_class, policy_class, jacobian_class = _loop_classes()
    known = (
        CrossingPointMeasurement,
        ArmMotion,
        TableCommand,
        ToolContactWrench,
        ForceGuidedInsertion,
        CellEstimatingController,
        estimator_class,
        active_class,
        policy_class,
        jacobian_class,
    )
    controller = built.extras["controller"]
    systems = controller.systems
    if not all(isinstance(system, known) for system in systems.values()):
        return False
    # The checks of a build, on the plants the diagram already has.
    kinematics = built.extras.get("start_kinematics")
    if kinematics is None:
        kinematics = built.extras["start_kinematics"] = start_kinematics(scenario, controller.plant, controller.models)
    q0 = start_configuration(kinematics, scenario.task)
    check_start_in_view(scenario, kinematics, q0)
    cell = built.cell
    check_start_free(scenario, cell, start=(q0, scenario.camera.theta0))

    # The station's start.
    for joint, value in zip(cell.models.joints, q0):
        joint.set_default_positions([value])
    cell.models.table_joint.set_default_angle(scenario.camera.theta0)
    built.systems["station"].GetSubsystemByName("wrist_sensor").set_tool(cell.plant, cell.models)
    built.extras["q0"] = q0
    # The controller's beliefs.
    believed = controller.kinematics
    believed.set_yaw_error(
        math.atan2(
            scenario.calibration.base_to_table_error, base_distance(controller.plant, controller.models, cell.params)
        )
    )
    _retarget_loop(systems, scenario, estimator_class, active_class, policy_class, jacobian_class)
    # The outcome's hooks.
    built.done = CellStop(built, scenario)
    built.rows = lambda logs, context: cell_rows(built, scenario, logs, context)
    return True


def _retarget_loop(systems, scenario, estimator_class, active_class, policy_class, jacobian_class):
    """The believed k (calibration.r_error, f_error) in the loop's systems (as
    :func:`partial_servo.diagrams.loop.loop_systems` and the cell's controller make them)."""
    from partial_servo.maths.estimating import tolerance_weights

    params = scenario.controller_parameters()
    model = None
    if scenario.uses_estimator:
        model = cell_estimator_model(scenario)
        weights = tolerance_weights(model, scenario.stop)
    for system in systems.values():
        if isinstance(system, estimator_class):
            system.model, system.weights = model, weights
            system._trace_weights = np.outer(weights, weights)
        elif isinstance(system, active_class):
            system.model, system.weights = model, weights
        elif isinstance(system, policy_class):
            system.params = scenario.policy_parameters()
        elif isinstance(system, CellEstimatingController):
            system.params, system.model, system.task = params, model, scenario.task
        elif isinstance(system, jacobian_class):
            system.params = params
        elif isinstance(system, ForceGuidedInsertion):
            system.expected_contact = float(scenario.task.goal_offset_px / params.k)
        elif isinstance(system, CrossingPointMeasurement):
            system.params = dataclasses.replace(system.params, camera=scenario.camera)
