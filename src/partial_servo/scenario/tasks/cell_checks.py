"""The robot cell's checks across scenario blocks (``TaskKind.validate`` of ``task: !InsertionCell``,
:mod:`partial_servo.scenario.tasks.cell`): the estimator's restrictions, the camera's circle clear
of the pipe, and a camera period in which the plant settles."""

from partial_servo.scenario.checks import require

CELL_MIN_PERIOD = 0.3  # [s]: the arm and the table settle within it (docs/ROBOT_CELL.md)
# The longest look the cell simulates: 10 s, at most 5,000 plant steps (about 5 s of computing a
# look at 1 ms steps; the shipped files take 20 to 200).
CELL_MAX_PERIOD = 10.0  # [s]
CELL_MAX_PLANT_STEPS = 5000


def check_cell(scenario, check_gain, warn):
    """The robot cell's checks across blocks: the estimator's restrictions, the camera's circle
    clear of the pipe, and a camera period in which the plant settles."""
    task, camera = scenario.task, scenario.camera
    if scenario.uses_estimator:
        require(
            scenario.controller.name == "estimating",
            "the robot cell runs the multi-view estimator only with controller.name: estimating "
            "(policy.name: active alone is not supported in the cell)",
        )
        require(
            scenario.estimator.model == "perspective",
            "the robot cell's camera is a real (perspective) one: estimator.model must be perspective",
        )
    require(
        camera.r > task.outer_radius + 0.05,
        f"camera.r = {camera.r} m puts the camera inside or against the pipe (outer "
        f"radius {task.outer_radius} m): the camera's circle must clear it by 5 cm",
    )
    require(
        camera.period >= 20 * task.plant.time_step * (1.0 - 1e-12),
        f"camera.period must hold at least 20 plant steps of task.plant.time_step (the plant settles "
        f"between images; fewer were measured unsettled, docs/ROBOT_CELL.md); got "
        f"{camera.period:g} s with {task.plant.time_step:g} s steps",
    )
    require(
        camera.period >= CELL_MIN_PERIOD,
        f"camera.period must be at least {CELL_MIN_PERIOD} s in the robot cell: the arm and the "
        "table settle to their commands within it (docs/ROBOT_CELL.md)",
    )
    steps = camera.period / task.plant.time_step
    require(
        camera.period <= CELL_MAX_PERIOD and steps <= CELL_MAX_PLANT_STEPS,
        f"camera.period must be at most {CELL_MAX_PERIOD:g} s and {CELL_MAX_PLANT_STEPS} plant steps in the robot "
        f"cell (a look simulates the whole period); got {camera.period:g} s, {steps:.0f} steps of "
        f"task.plant.time_step",
    )
