"""Factory of the image-based visual servoing diagram (task ``!IbvsPoints``) and its record's rows.

Wiring (all discrete, one period = one sampling time dt, every update at offset 0)::

    FreeFlyingCamera.X_WC -----------> PointFeatureMeasurement.X_WC
    image_error, jacobian, valid ----> JacobianController (jacobian_input: J = L_e)
    JacobianController.move ---------> FreeFlyingCamera.velocity      (V = -lam pinv(L_e) E)

The camera's pose is the only state. At tick j the features, the interaction matrix and the
velocity V_j are feedthrough functions of X_WC_j; the update applies V_j over dt,
X_WC_{j+1} = X_WC_j exp(V_j dt). As in every diagram of the project, row j of the logs holds
step j: the image of the pose before the j-th command, and that command. The controller is
the paper's JacobianController; its ``move`` port carries the camera's velocity V (visual
servoing's order [linear; angular], m/s and rad/s), which the camera integrates.

Frames: W = O, the object's frame (the object is fixed at the origin); C the camera (+x right,
+y down, +z forward). The record's pose q_j is ViSP's pose vector of cMo = X_CO = X_WC^-1.
"""

import logging

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from partial_servo.diagrams.loop import BuiltDiagram, add_loggers
from partial_servo.maths import ibvs
from partial_servo.maths.jacobians import numerical_rank
from partial_servo.systems import FreeFlyingCamera, JacobianController, PointFeatureMeasurement

_logger = logging.getLogger(__name__)

LOGGED_PORTS = {
    "pose": ("camera", "pose"),
    "X_WC": ("camera", "X_WC"),
    "image_error": ("measurement", "image_error"),
    "valid": ("measurement", "valid"),
    "move": ("controller", "move"),
    "features": ("measurement", "features"),
    "depth": ("measurement", "depth"),
    "jacobian": ("measurement", "jacobian"),
}


def build_ibvs_diagram(scenario, log=True):
    """Build the IBVS look-and-move diagram of an IbvsPoints scenario.

    Args:
        scenario: a validated :class:`partial_servo.scenario.Scenario` whose task is IbvsPoints.
        log: add ``VectorLogSink``s (``LogVectorOutput``) sampled every period for LOGGED_PORTS.

    Returns:
        :class:`partial_servo.diagrams.loop.BuiltDiagram`; systems named camera,
        measurement, controller.
    """
    task, camera = scenario.task, scenario.camera
    s_star, Z_star = task.desired_features()
    builder = DiagramBuilder()
    systems = {
        "camera": FreeFlyingCamera(ibvs.camera_pose_vector(task.initial_pose()), camera.period),
        "measurement": PointFeatureMeasurement(task.object_points(), s_star, Z_star, task.interaction),
        "controller": JacobianController(
            scenario.controller_parameters(), jacobian_input=True, shaping=task.velocity_shaping()
        ),
    }
    for name, system in systems.items():
        builder.AddNamedSystem(name, system)
    flying, measurement, controller = systems["camera"], systems["measurement"], systems["controller"]
    builder.Connect(flying.GetOutputPort("X_WC"), measurement.GetInputPort("X_WC"))
    for name in ("image_error", "jacobian", "valid"):
        builder.Connect(measurement.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("move"), flying.GetInputPort("velocity"))
    loggers = {}
    if log:
        loggers = add_loggers(
            builder, {name: systems[system].GetOutputPort(port) for name, (system, port) in LOGGED_PORTS.items()}
        )
    diagram = builder.Build()
    diagram.set_name(f"ibvs_{len(task.points)}_points")
    built = BuiltDiagram(diagram=diagram, systems=systems, loggers=loggers)
    # Done when converged, or when the features are lost (the run cannot go on).
    built.done = lambda sample: bool(
        sample["valid"][0] <= 0.5 or scenario.task.done(sample["image_error"], scenario.stop)
    )
    built.rows = lambda logs, context: ibvs_rows(built, scenario, logs, context)
    return built


def pose_changes(X_WC, velocity, dt):
    """dP_j = q_{j+1} - q_j: the change of the pose vector of cMo that V_j makes over dt, for
    logged X_WC (n, 12) and V (n, 6) (the last row's is the command that was not applied)."""
    return np.array(
        [
            ibvs.object_pose_vector(ibvs.integrate_camera(X, V, dt)) - ibvs.object_pose_vector(X)
            for X, V in zip(X_WC, velocity)
        ]
    )


def ibvs_rows(built, scenario, logs, root_context):
    """The record's rows of an IBVS run (the task's ``rows`` hook of :func:`partial_servo.pipeline.build`).

    Rows: ``pose`` q_j (ViSP's pose vector of cMo), ``image_error`` E_j, ``valid``, ``move``
    dP_j = q_{j+1} - q_j (:func:`pose_changes`), no camera angle (theta and camera_step 0).
    Extras per row: ``err_norm`` |E_j|, the velocity command ``vx`` ... ``wz`` [m/s, rad/s],
    the camera's centre in O ``camera_x_m``, ``camera_y_m``, ``camera_z_m``, each point's
    pixel coordinates ``u{i}_px``, ``v{i}_px`` (camera.f, task.principal_point), and the
    interaction matrices ``jacobian`` (n, 2m x 6) for Theorem 1's check. Summary entries: the
    interaction, the first velocity, the final |E|, the rank of the final L, whether the
    features stayed in the image, and the null space of the final L where it has one.

    Returns:
        (rows, extra, summary, done rows: |E_j| < stop.eps and valid).
    """
    task, camera = scenario.task, scenario.camera
    count = logs["pose"].shape[0]
    velocity = logs["move"]
    valid = logs["valid"] > 0.5
    rows = {
        "pose": logs["pose"],
        "theta": np.zeros((count, 1)),
        "image_error": logs["image_error"],
        "valid": valid,
        "move": pose_changes(logs["X_WC"], velocity, camera.period),
        "camera_step": np.zeros(count),
    }
    # Where the features were lost (a point behind the camera) there is no error to report: NaN.
    error_norm = np.where(valid[:, 0], np.linalg.norm(logs["image_error"], axis=1), np.nan)
    extra = {"err_norm": error_norm}
    extra.update({label: velocity[:, i] for i, label in enumerate(ibvs.VELOCITY_LABELS)})
    centres = logs["X_WC"].reshape(count, 3, 4)[:, :, 3]
    extra.update({f"camera_{axis}_m": centres[:, i] for i, axis in enumerate("xyz")})
    pixels = np.array([ibvs.pixel_coordinates(s, camera.f, task.principal_point) for s in logs["features"]])
    for i in range(pixels.shape[1]):
        extra[f"u{i + 1}_px"] = np.where(valid[:, 0], pixels[:, i, 0], np.nan)
        extra[f"v{i + 1}_px"] = np.where(valid[:, 0], pixels[:, i, 1], np.nan)
    extra["jacobian"] = logs["jacobian"]
    done = task.done(logs["image_error"], scenario.stop) & valid[:, 0]
    lost = np.flatnonzero(~valid[:, 0])
    # The run stops at the first row whose features are lost (the monitor's rule too).
    stop_rows = done | (np.arange(count) == lost[0] if lost.size else np.zeros(count, dtype=bool))
    measured = np.flatnonzero(valid[:, 0])
    last = int(np.flatnonzero(done)[0]) if np.any(done) else (int(measured[-1]) if measured.size else 0)
    L_last = logs["jacobian"][last].reshape(task.maths.error_size, task.maths.pose_size)
    width, height = task.image_size
    inside = (pixels[..., 0] >= 0.0) & (pixels[..., 0] <= width) & (pixels[..., 1] >= 0.0) & (pixels[..., 1] <= height)
    summary = {
        "interaction": task.interaction,
        "first_velocity": velocity[0].tolist(),
        "converged": bool(np.any(done)),
        "final_error_norm": float(error_norm[last]) if valid[last, 0] else None,
        "features_lost_step": int(lost[0]) if lost.size else None,
        "interaction_rank": numerical_rank(L_last, scenario.controller.rank_tolerance),
        "features_in_image": bool(np.all(inside[: last + 1][valid[: last + 1, 0]])),
    }
    basis = ibvs.null_space(L_last, scenario.controller.rank_tolerance)
    if basis.shape[1]:
        summary["partial_information"] = {
            "null_space_dimension": int(basis.shape[1]),
            "null_space_of_final_L": basis.T.tolist(),
            "note": (
                f"every interaction matrix has rank {summary['interaction_rank']} < 6: the twists of "
                "its null space (each point sliding along its line of sight) are never observed. "
                "Consecutive matrices differ only because the camera moved, so a block of them spans "
                "the pose space only at the level of that motion (Theorem 1's margin stays near its "
                "tolerance): the features converge, the pose need not reach task.desired_pose"
            ),
        }
    if lost.size:
        _logger.warning(
            "the features were lost at step %d (a point behind the camera): the run stops there", int(lost[0])
        )
    return rows, extra, summary, stop_rows
