"""Drake LeafSystems of the look-and-move loop. Each is a scalar-convertible TemplateSystem
(float and AutoDiffXd) so that diagrams built from them can be linearised (the free-flying
camera and the point-feature measurement are image-based visual servoing's). The robot cell's
double-only systems are in :mod:`partial_servo.cell.systems`.

The names below are imported on first use (PEP 562): a run needs only its own systems. Their
classes are made with pydrake's module lookup of :mod:`partial_servo.systems.template_lookup`
(the same answer without reading the source of every frame on the stack).
"""

import importlib

from partial_servo.systems import template_lookup

template_lookup.install()

_MODULE_OF = {
    "CameraPolicy": "camera_policy",
    "FreeFlyingCamera": "free_flying_camera",
    "ImageCorruption": "image_corruption",
    "ImageMeasurement": "image_measurement",
    "JacobianController": "jacobian_controller",
    "LookAndMoveRobot": "look_and_move_robot",
    "OcclusionSchedule": "occlusion",
    "PixelNoise": "image_corruption",
    "PointFeatureMeasurement": "point_features",
    "TurntableCamera": "turntable_camera",
}
_MODULE_OF.update({f"{name}_": module for name, module in _MODULE_OF.items()})

__all__ = sorted(_MODULE_OF)


def __getattr__(name):
    if name not in _MODULE_OF:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_MODULE_OF[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
