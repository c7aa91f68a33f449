"""The scenario's checks: the one error type of bad input, and the checks every block uses."""

import logging
import math

_logger = logging.getLogger("partial_servo.scenario")


class ScenarioError(ValueError):
    """A scenario file or override that cannot be used; the message is one line for users."""


def require(condition, message):
    """Raise :class:`ScenarioError` with ``message`` unless ``condition``."""
    if not condition:
        raise ScenarioError(message)


def finite(name, value):
    require(value is not None and math.isfinite(value), f"{name} must be a finite number (got {value})")


def finite_list(name, values, size=None, order=None):
    """``values`` set, of ``size`` entries when given (``order``: their names, said in the error),
    all finite numbers."""
    require(values is not None, f"{name} must be set")
    if size is not None:
        named = f" ({', '.join(order)})" if order else ""
        require(len(values) == size, f"{name} must have {size} entries{named}; got {len(values)}")
    require(all(v is not None and math.isfinite(v) for v in values), f"{name} must hold finite numbers")


def check_initial_view(scenario):
    """The object must start in front of every camera on the circle (else nothing is ever
    measured): ``task.image_error`` of the initial pose from each camera angle."""
    from partial_servo.maths.frames import camera_pose_in_world

    task, camera = scenario.task, scenario.camera
    for theta in scenario.camera_angles:
        X_WC = camera_pose_in_world(theta, camera.r, camera.axis_offset)
        _, valid = task.image_error(task.initial_pose(), X_WC, camera)
        require(
            bool(valid),
            f"the initial pose task.p0 is not measurable from the camera at theta = {theta:g} ({task.unmeasurable})",
        )


def warn_static_camera(scenario):
    """Warn that a static camera with a rank-deficient image Jacobian cannot converge."""
    maths = scenario.task.maths
    if scenario.policy.name == "static":
        _logger.warning(
            "policy 'static' with a rank-deficient image Jacobian (rank %d < %d): the pose error "
            "along the null space is never corrected, the loop cannot converge",
            maths.rank,
            maths.pose_size,
        )


def check_kinematic(scenario, check_gain, warn):
    """The kinematic turntable tasks' checks across blocks: the start in view; with ``warn``, a
    static camera."""
    check_initial_view(scenario)
    if warn:
        warn_static_camera(scenario)
