"""The scenario: one dataclass of the task (chosen by its YAML tag) and the shared blocks.

Every default lives in the blocks, once: the shared ones in :mod:`.blocks`, each kind of task's
in its module under :mod:`.tasks`, Drake's configs' checks in :mod:`.drake_configs`. Each block
checks its own ranges (``validate``); :meth:`Scenario.validate` checks the blocks that apply to
the task (:class:`partial_servo.scenario.registry.TaskKind`) and then the task kind's checks
across blocks. ``task.p0`` is always the initial pose *error* P (the paper's notation).

The ``task`` field's type is the union of the registered kinds of task, kept up to date by the
registry (a user's task registered later joins it). Nothing downstream compares task types or
names: it asks the task's kind (:func:`partial_servo.scenario.registry.kind_of`).

This module must not use ``from __future__ import annotations``: ``yaml_load_typed`` reads the
annotations as types.
"""

import functools
import operator
from dataclasses import dataclass, field

from pydrake.systems.analysis import SimulatorConfig

from partial_servo.maths.camera_policies import PolicyParameters
from partial_servo.maths.estimator_model import GAUSS_NEWTON_TOLERANCE, EstimatorModel, PoseErrorMeasurement
from partial_servo.maths.jacobians import ControllerParameters
from partial_servo.scenario import registry
from partial_servo.scenario.blocks import Calibration, Camera, Controller, Estimator, Policy, Robot, Stop
from partial_servo.scenario.cell_interface import Cell
from partial_servo.scenario.checks import require
from partial_servo.scenario.drake_configs import validate_simulator_config


@dataclass
class Scenario:
    """One run: the task (a tagged variant) and the shared blocks.

    The YAML file reads ``task: !RodTask {...}``, then ``camera``, ``robot``, ``controller``,
    ``calibration``, ``policy``, ``stop``, ``cell`` (the robot cell's interface) and ``simulator``
    (Drake's SimulatorConfig).
    """

    task: object = field(default_factory=registry.default_task)
    camera: Camera = field(default_factory=Camera)
    robot: Robot = field(default_factory=Robot)
    controller: Controller = field(default_factory=Controller)
    calibration: Calibration = field(default_factory=Calibration)
    policy: Policy = field(default_factory=Policy)
    estimator: Estimator = field(default_factory=Estimator)
    stop: Stop = field(default_factory=Stop)
    cell: Cell = field(default_factory=Cell)
    simulator: SimulatorConfig = field(default_factory=SimulatorConfig)

    @property
    def moving_camera(self):
        """Whether a turntable camera moves between looks (not the fixed stereo pair, nor the
        free-flying IBVS camera, which has no camera angle)."""
        return self.kind.turntable

    @property
    def camera_on_circle(self):
        """Whether the camera(s) sit on the circle about the goal with an angle theta (every
        task but the free-flying IBVS camera)."""
        return self.kind.on_circle

    @property
    def camera_angles(self):
        """The initial angle of every camera, the fixed cameras' (a task with ``camera_angles``,
        the stereo pair) or the turntable camera's."""
        return [float(theta) for theta in getattr(self.task, "camera_angles", [self.camera.theta0])]

    @property
    def uses_estimator(self):
        """Whether the diagram has the multi-view estimator (the estimating controller or the
        active policy)."""
        kind = registry.controllers().get(self.controller.name)
        return (kind is not None and kind.estimating) or (self.moving_camera and self.policy.name == "active")

    def estimator_model(self):
        """The estimator's beliefs: its model, the believed r and f, its priors and noises."""
        r_hat, f_hat = self.calibration.believed(self.camera)
        block, maths = self.estimator, self.task.maths
        prior = [
            block.prior_position_std if i < maths.position_size else block.prior_slope_std
            for i in range(maths.pose_size)
        ]
        return EstimatorModel(
            measure=PoseErrorMeasurement(self.task),
            pose_size=maths.pose_size,
            error_size=maths.error_size,
            noise_size=maths.noise_size,
            position_size=maths.position_size,
            model=block.model,
            r_hat=r_hat,
            f_hat=f_hat,
            pixel_noise=block.pixel_noise,
            prior_std=tuple(prior),
            calibration_std=block.calibration_std,
            move_noise=(block.move_noise, block.move_noise_abs),
            gate=block.gate_probability,
            iterations=block.iterations,
            learn_noise=block.learn_noise,
            noise_prior_weight=block.noise_prior_weight,
            robust_dof=block.robust_dof,
            derivatives=block.derivatives,
            # the reference route (autodiff) makes every Gauss-Newton iteration, as before the closed forms
            gauss_newton_tolerance=-1.0 if block.derivatives == "autodiff" else GAUSS_NEWTON_TOLERANCE,
        )

    def controller_parameters(self):
        """The controller's law with its beliefs of r and f (one view per camera)."""
        return ControllerParameters(
            task=self.task.maths,
            lam=self.controller.lam,
            k=self.calibration.believed_scale(self.camera),
            rank_tolerance=self.controller.rank_tolerance,
            camera_count=len(self.camera_angles),
            gain=self.controller.adaptive_gain(),
        )

    def policy_parameters(self):
        """The camera policy's rule; it converts ix to cX with the controller's belief of f / r."""
        return PolicyParameters(
            name=self.policy.name,
            camera_step=self.camera.step,
            first_direction=self.policy.first_direction,
            switch_period=self.policy.switch_period,
            first_subtask=self.policy.first_subtask_index(self.task),
            k=self.calibration.believed_scale(self.camera),
        )

    @property
    def imperfect_truth(self):
        """The imperfect-truth knobs this scenario sets (their paths; none: the ideal truth of
        the paper, every move and camera step executed exactly, every image measured)."""
        camera, robot = self.camera, self.robot
        values = {
            "robot.move_error": robot.move_error,
            "robot.move_noise": robot.move_noise,
            "camera.step_error": camera.step_error,
            "camera.outlier_probability": camera.outlier_probability if camera.outlier_px > 0.0 else 0.0,
            "camera.dropout_probability": camera.dropout_probability,
        }
        return [path for path, value in values.items() if value != 0.0]

    @property
    def kind(self):
        """The task's :class:`partial_servo.scenario.registry.TaskKind`."""
        return registry.kind_of(self.task)

    def validate(self, check_gain=True, warn=True):
        """Check the task, every shared block that applies to it, the checks across blocks, and
        then the task kind's own (which warn, with ``warn``, about a static camera or fixed
        cameras whose views never span the pose space); return self."""
        kind = self.kind
        skipped = kind.not_applicable
        self.task.validate()
        self.camera.validate()
        self.controller.validate(check_gain and not kind.own_gain_check)
        for name in ("calibration", "estimator", "robot"):
            if name not in skipped:
                getattr(self, name).validate()
        self.stop.validate()
        if "cell" not in skipped:
            self.cell.validate()
            steps = self.camera.period / self.task.plant.time_step
            require(
                self.cell.interface == "simulated" or abs(steps - round(steps)) < 1e-9 * steps,
                f"cell.interface: lcm steps the two Diagrams a plant step at a time: camera.period "
                f"({self.camera.period} s) must be a whole number of task.plant.time_step "
                f"({self.task.plant.time_step} s)",
            )
            require(
                self.cell.camera_timeout == 0.0 or self.cell.camera_timeout > self.camera.period,
                f"cell.camera_timeout ({self.cell.camera_timeout} s) must exceed camera.period "
                f"({self.camera.period} s), or be 0 (two and a half periods)",
            )
        validate_simulator_config(self.simulator)
        if self.uses_estimator:
            able = [name for name, other in registry.task_kinds().items() if other.estimator]
            require(
                kind.estimator,
                "controller.name: estimating and policy.name: active need a turntable camera "
                f"task ({', '.join(able)}), not a {kind.name}",
            )
        if self.moving_camera:
            self.policy.validate(self.task)
            if self.policy.name != "static":
                require(self.camera.step > 0.0, f"camera.step must be positive for policy {self.policy.name!r}")
        if "calibration.base_to_table_error" in skipped:
            require(
                self.calibration.base_to_table_error == 0.0,
                "calibration.base_to_table_error applies only to the robot cell",
            )
        if kind.validate is not None:
            kind.validate(self, check_gain, warn)
        return self


def _set_task_union():
    """Type the ``task`` field as the union of the registered kinds (``yaml_load_typed`` reads
    it to match the task's tag)."""
    registry.load_builtin_tasks()
    blocks = tuple(kind.block for kind in registry.registered_tasks().values())
    union = functools.reduce(operator.or_, blocks) if blocks else object
    Scenario.__annotations__["task"] = union
    Scenario.__dataclass_fields__["task"].type = union


registry.on_task_change(_set_task_union)
_set_task_union()
