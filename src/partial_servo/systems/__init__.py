"""Drake LeafSystems of the look-and-move loop. Each is a scalar-convertible TemplateSystem
(float and AutoDiffXd) so that diagrams built from them can be linearised."""

from partial_servo.systems.camera_policy import CameraPolicy, CameraPolicy_
from partial_servo.systems.jacobian_controller import JacobianController, JacobianController_
from partial_servo.systems.look_and_move_robot import LookAndMoveRobot, LookAndMoveRobot_
from partial_servo.systems.occlusion import OcclusionSchedule, OcclusionSchedule_
from partial_servo.systems.measurement import WeakPerspectiveMeasurement, WeakPerspectiveMeasurement_
from partial_servo.systems.turntable_camera import TurntableCamera, TurntableCamera_

__all__ = [
    "CameraPolicy", "CameraPolicy_", "JacobianController", "JacobianController_",
    "LookAndMoveRobot", "LookAndMoveRobot_", "OcclusionSchedule", "OcclusionSchedule_", "TurntableCamera", "TurntableCamera_",
    "WeakPerspectiveMeasurement", "WeakPerspectiveMeasurement_",
]
