"""The one wiring of the look-and-move loop, shared by the kinematic diagrams and the robot cell.

The loop is chosen here, once: the controller by ``controller.name`` (the paper's
:class:`partial_servo.systems.JacobianController`, the estimating controller, or a user's
registered one, :func:`partial_servo.scenario.registry.register_controller`), the camera policy
by ``policy.name`` (:class:`partial_servo.systems.CameraPolicy` for every pure rule of
:mod:`partial_servo.maths.camera_policies`, a user's included, or the estimator's
``ActiveCameraPolicy``), and the multi-view estimator where either needs it. It is wired once,
by port name (:func:`connect_loop`)::

    measurement.image_error, .valid, camera theta --> estimator, controller, policy (the inputs
                                                      of those names each system declares)
    estimator outputs (estimate, state_estimate, confident, covariance, ...) --> the same-named
                                                      inputs of the controller and the policy
    controller.move --> the robot (move sinks), the estimator and the policy
    policy.camera_step --> the camera (the camera-step sink)

A system whose input has no source of its name in the loop is refused with its name. Also here:
the diagrams' shared parts, :class:`BuiltDiagram`, the pixel noise, the imperfect truth's image
corruption and the loggers.
"""

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from pydrake.systems.framework import TriggerType
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from partial_servo.scenario import ScenarioError, registry
from partial_servo.systems import CameraPolicy, JacobianController

# What the kinematic diagrams log of the estimator (the cell logs fewer: cell.diagram).
ESTIMATOR_LOGS = ("estimate", "covariance_trace", "innovation", "consistent", "confident")


@dataclass
class BuiltDiagram:
    """A built diagram and its named handles: ``systems[name]``, ``loggers[name]`` (the
    ``VectorLogSink``s sampled once per look-and-move period), for the robot cell the ``cell``
    handles (:class:`partial_servo.cell.model.Cell`) and ``extras``. The loggers are sampled at
    t_j + ``sample_offset`` of every period; ``done`` (the latest logged sample {name: vector}
    -> bool) and ``rows`` (logs, root context -> the record's rows, extra columns, summary
    entries, done rows) are the task's, set by its factory; ``initialized`` (root context ->
    None), where set, runs after ``Simulator.Initialize`` (the cell's Meshcat markers);
    ``restart`` (root context -> None), where set, runs before every run's initialisation, in a
    new context or a reused one (the cell's fresh renderer: ``Cell.fresh_renderer``)."""

    diagram: Any
    systems: dict
    loggers: dict
    cell: Any = None
    extras: dict = field(default_factory=dict)
    sample_offset: float = 0.0
    done: Callable[[dict], bool] | None = None
    rows: Callable[..., tuple] | None = None
    initialized: Callable[[Any], None] | None = None
    restart: Callable[[Any], None] | None = None


def add_pixel_noise(builder, name, scenario, camera_index=0):
    """Gaussian pixel noise of std camera.pixel_noise [px], one draw per image from the run's
    seed (:class:`partial_servo.systems.PixelNoise`), or zeros."""
    size = scenario.task.maths.noise_size
    if scenario.camera.pixel_noise > 0.0:
        from partial_servo.systems import PixelNoise

        return builder.AddNamedSystem(name, PixelNoise(scenario.task, scenario.camera, camera_index))
    return builder.AddNamedSystem(name, ConstantVectorSource(np.zeros(size)))


def connect_image_path(builder, name, scenario, noise, measurement, camera_index=0):
    """Connect the pixel noise to an ``ImageMeasurement``, through an
    :class:`partial_servo.systems.ImageCorruption` (named ``name``) where the scenario's images
    have outliers or are lost (``camera.outlier_probability``, ``camera.dropout_probability``);
    else directly, as the ideal truth.

    Returns:
        The system whose ``image_error`` and ``valid`` outputs the loop reads: the corruption,
        or the measurement itself.
    """
    if not scenario.camera.corrupts_images:
        builder.Connect(noise.get_output_port(0), measurement.GetInputPort("pixel_noise"))
        return measurement
    from partial_servo.systems import ImageCorruption

    corruption = builder.AddNamedSystem(name, ImageCorruption(scenario.task, scenario.camera, camera_index))
    builder.Connect(noise.get_output_port(0), corruption.GetInputPort("pixel_noise"))
    builder.Connect(corruption.GetOutputPort("pixel_noise"), measurement.GetInputPort("pixel_noise"))
    for port in ("image_error", "valid"):
        builder.Connect(measurement.GetOutputPort(port), corruption.GetInputPort(port))
    return corruption


def add_loggers(builder, ports):
    """``LogVectorOutput`` of each {name: output port}, sampled once per period by a forced
    publish from the pipeline's monitor (:func:`partial_servo.pipeline.run`), at t_j +
    ``sample_offset``: the one instant of each period at which every signal belongs to step j."""
    loggers = {}
    for name, port in ports.items():
        loggers[name] = LogVectorOutput(port, builder, {TriggerType.kForced})
        loggers[name].set_name(f"log_{name}")
    return loggers


def estimating_controller(scenario, model, period, offset):
    """The kinematic tasks' estimating controller (the cell passes its own)."""
    from partial_servo.systems.estimating import EstimatingController

    return EstimatingController(scenario.controller_parameters(), scenario.controller.lam_estimate)


def loop_systems(scenario, period, offset=0.0, model=None, make_estimating=estimating_controller):
    """{"estimator" (where used), "controller", "policy"}: the loop's systems for ``scenario``.

    Args:
        period, offset: the look-and-move period and the updates' time within it [s].
        model: the estimator's :class:`partial_servo.maths.estimating.EstimatorModel` (default
            ``scenario.estimator_model()``).
        make_estimating: ``(scenario, model, period, offset) -> system``, the estimating
            controller of this diagram.
    """
    controller = registry.controllers()[scenario.controller.name]
    systems, weights = {}, None
    if scenario.uses_estimator:
        from partial_servo.maths.estimating import tolerance_weights
        from partial_servo.systems.estimating import MultiViewEstimator

        model = model if model is not None else scenario.estimator_model()
        weights = tolerance_weights(model, scenario.stop)
        systems["estimator"] = MultiViewEstimator(model, scenario.estimator.confident_std, weights, period, offset)
    if controller.system is not None:
        systems["controller"] = registry.resolve(controller.system)(scenario, period, offset)
    elif controller.estimating:
        systems["controller"] = make_estimating(scenario, model, period, offset)
    else:
        systems["controller"] = JacobianController(scenario.controller_parameters())
    if scenario.policy.name == "active":
        from partial_servo.systems.estimating import ActiveCameraPolicy

        systems["policy"] = ActiveCameraPolicy(
            model,
            scenario.camera.step,
            weights,
            scenario.policy.first_direction,
            period,
            offset,
            scenario.estimator.confident_std,
        )
    else:
        systems["policy"] = CameraPolicy(scenario.policy_parameters(), scenario.task.maths, period, offset)
    return systems


def connect_inputs(builder, system, sources):
    """Connect every input port of ``system`` to the output port of its name in ``sources``
    ({port name: OutputPort}, e.g. ``image_error``, ``jacobian``, ``theta``); a port without a source
    is a ScenarioError that names it and the sources there are (how a user's controller is wired)."""
    for index in range(system.num_input_ports()):
        port = system.get_input_port(index)
        name = port.get_name()
        if name not in sources:
            raise ScenarioError(
                f"{system.get_name()}'s input {name!r} has no source in the look-and-move loop "
                f"(it offers {', '.join(sorted(sources))})"
            )
        builder.Connect(sources[name], port)


def connect_loop(builder, systems, measurement, theta, move_sinks, camera_step_sink, estimator_logs=ESTIMATOR_LOGS):
    """Wire the loop's systems (:func:`loop_systems`) by port name (the module docstring).

    Args:
        measurement: the system with the ``image_error`` and ``valid`` outputs.
        theta: the camera angle's output port; ``move_sinks``: input ports that take the move;
        camera_step_sink: the camera's input port of the camera step.
        estimator_logs: the estimator's outputs to log.

    Returns:
        {name: output port} of the loop's extra signals to log (the estimator's, the
        controller's ``law`` where it has one).
    """
    controller, policy, estimator = systems["controller"], systems["policy"], systems.get("estimator")
    move = controller.GetOutputPort("move")
    sources = {name: measurement.GetOutputPort(name) for name in ("image_error", "valid")}
    sources["theta"] = theta
    if estimator is not None:
        connect_inputs(builder, estimator, {**sources, "move": move})
        for index in range(estimator.num_output_ports()):
            port = estimator.get_output_port(index)
            sources[port.get_name()] = port
    connect_inputs(builder, controller, sources)
    connect_inputs(builder, policy, {**sources, "move": move})
    for sink in move_sinks:
        builder.Connect(move, sink)
    builder.Connect(policy.GetOutputPort("camera_step"), camera_step_sink)
    ports = {name: estimator.GetOutputPort(name) for name in estimator_logs} if estimator is not None else {}
    if estimator is not None and controller.HasOutputPort("law"):
        ports["law"] = controller.GetOutputPort("law")
    return ports


def kinematic_rows(scenario, logs):
    """The record's rows of a kinematic diagram's logs (the pipeline's ``rows`` hook): the
    shared rows, the extra columns of the commanded camera angle (``camera.step_error``) and of
    the estimator where it ran, no summary entries, and the rows where the task converged."""
    count = logs["pose"].shape[0]
    if "theta" in logs:
        theta, camera_step = logs["theta"], logs["camera_step"][:, 0]
    else:  # fixed cameras: one angle per camera
        theta = np.tile(np.asarray(scenario.camera_angles, dtype=float), (count, 1))
        camera_step = np.zeros(count)
    rows = {
        "pose": logs["pose"],
        "theta": theta,
        "image_error": logs["image_error"],
        "valid": logs["valid"] > 0.5,
        "move": logs["move"],
        "camera_step": camera_step,
    }
    extra = {}
    if "theta_commanded" in logs:  # camera.step_error: the angle the controllers got [rad]
        extra["theta_commanded"] = logs["theta_commanded"][:, 0]
    if "estimate" in logs:  # the multi-view estimator's columns
        labels = scenario.task.maths.pose_labels
        extra.update({f"Phat_{label}": logs["estimate"][:, i] for i, label in enumerate(labels)})
        for name in ("covariance_trace", "innovation"):
            extra[name] = logs[name][:, 0]
        extra["consistent"] = logs["consistent"][:, 0] > 0.5
        extra["confident"] = logs["confident"][:, 0] > 0.5
        if "law" in logs:
            extra["law"] = logs["law"][:, 0].astype(int)
    return rows, extra, {}, scenario.task.converged(logs["pose"], scenario.stop)


def with_kinematic_hooks(built, scenario):
    """Set a kinematic diagram's ``done`` (converged) and ``rows`` (:func:`kinematic_rows`)."""
    built.done = lambda sample: bool(scenario.task.converged(sample["pose"], scenario.stop))
    built.rows = lambda logs, context: kinematic_rows(scenario, logs)
    return built
