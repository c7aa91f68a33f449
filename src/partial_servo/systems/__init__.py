"""Drake LeafSystems of the look-and-move loop. Each is a scalar-convertible TemplateSystem
(float and AutoDiffXd) so that diagrams built from them can be linearised (the free-flying
camera and the point-feature measurement are image-based visual servoing's). The robot cell's
double-only systems are in :mod:`partial_servo.cell.systems`."""

from partial_servo.systems.camera_policy import CameraPolicy, CameraPolicy_
from partial_servo.systems.free_flying_camera import FreeFlyingCamera, FreeFlyingCamera_
from partial_servo.systems.image_measurement import ImageMeasurement, ImageMeasurement_
from partial_servo.systems.jacobian_controller import JacobianController, JacobianController_
from partial_servo.systems.look_and_move_robot import LookAndMoveRobot, LookAndMoveRobot_
from partial_servo.systems.occlusion import OcclusionSchedule, OcclusionSchedule_
from partial_servo.systems.point_features import PointFeatureMeasurement, PointFeatureMeasurement_
from partial_servo.systems.turntable_camera import TurntableCamera, TurntableCamera_

__all__ = [
    "CameraPolicy", "CameraPolicy_", "FreeFlyingCamera", "FreeFlyingCamera_", "ImageMeasurement",
    "ImageMeasurement_", "JacobianController", "JacobianController_", "LookAndMoveRobot",
    "LookAndMoveRobot_", "OcclusionSchedule", "OcclusionSchedule_", "PointFeatureMeasurement",
    "PointFeatureMeasurement_", "TurntableCamera", "TurntableCamera_",
]
