"""The outputs reference: every key of ``summary.json``, every column of ``trajectory.csv`` and of
a campaign's ``results.csv``, with its unit, the runs that write it and its meaning.

Written here, beside the writers, and checked against what runs write (``tests/test_outputs_reference.py``
runs every kind of task and asserts that each key and column a run writes is described here and
that each described one is written by some run), so that the page cannot drift from the code.
:func:`markdown` is the page of the documentation site (``docs/_generated/outputs_reference.md``).

A trajectory column is described by a pattern: ``<label>`` is one of the task's labels (its error
labels ``ix``, ``iy``, ``i_alpha``; its pose labels ``X``, ``Y``, ``Z``, ``dalpha``, ``dbeta``; the
IBVS task's ``x1``, ``tx``, ...), ``<i>`` a camera's or a feature's number from 1.
"""

import re
from dataclasses import dataclass

ALL = "every run"
KINEMATIC = "point, rod, stereo pair"
ROD = "rod, stereo pair, robot cell"
CELL = "robot cell"
IBVS = "IBVS"
ESTIMATING = "estimating controller (controller.name: estimating)"


@dataclass(frozen=True)
class Output:
    """One key or column: its ``name`` (a pattern for columns), ``unit`` ("" where none or a
    name), the runs that write it (``where``) and its ``meaning``."""

    name: str
    unit: str
    where: str
    meaning: str

    def matches(self, written: str) -> bool:
        """Whether the written key or column ``written`` is this one (``<label>``, ``<i>``)."""
        pattern = (
            re.escape(self.name)
            .replace(re.escape("<label>"), r"[A-Za-z_][A-Za-z_0-9]*?")
            .replace(re.escape("<i>"), r"\d+")
        )
        return re.fullmatch(pattern, written) is not None


SUMMARY = [
    Output("task", "", ALL, "The task's kind, its YAML tag's name (`RodTask`, `InsertionCell`, ...)."),
    Output("converged", "", ALL, "Whether the task's stop rule held (`stop.*`; the cell: inserted and settled)."),
    Output("steps", "looks", ALL, "The look-and-move steps until the stop, or `stop.max_steps`."),
    Output(
        "travel",
        "m",
        ALL,
        "The path length of the controlled point (the sum of |dP|'s position part; IBVS: the camera's centre).",
    ),
    Output("final_image_error", "px", ALL, "E at the last step, in the order of the task's error labels."),
    Output("final_pose_error", "m, 1, rad", ALL, "P at the last step, in the order of the task's pose labels."),
    Output("unmeasurable_steps", "looks", ALL, "Steps at which no camera measured the task (E not valid)."),
    Output("wall_time_s", "s", ALL, "The wall time of the simulation (the build apart)."),
    Output("build_time_s", "s", ALL, "The wall time of building the diagram."),
    Output("simulated_time_s", "s", ALL, "The simulated time (steps x `camera.period`)."),
    Output("real_time_factor", "1", ALL, "simulated_time_s / wall_time_s."),
    Output("steps_simulated", "rows", ALL, "The rows logged (steps + 1: the start and each look)."),
    Output("final_distance", "m", "point", "The point's final distance from the goal, |P|."),
    Output("final_position_error_m", "m", ROD, "The rod's end from the goal (the cell: from the insertion goal)."),
    Output("final_angle_error_deg", "deg", ROD, "The angle between the rod's axis and the pipe's at the end."),
    Output("final_translation_error_m", "m", IBVS, "The camera's final distance from its desired pose."),
    Output("final_rotation_error_rad", "rad", IBVS, "The angle of the camera's final rotation from its desired one."),
    Output("final_error_norm", "1", IBVS, "|e| of the normalised feature error at the last step (null if lost)."),
    Output("first_velocity", "m/s, rad/s", IBVS, "The first commanded camera velocity (vx, vy, vz, wx, wy, wz)."),
    Output("features_lost_step", "look", IBVS, "The first step at which a feature left the image (null: none)."),
    Output("interaction", "", IBVS, "The interaction matrix used (`task.interaction`: current, desired, mean)."),
    Output("interaction_rank", "", IBVS, "The numerical rank of the last interaction matrix."),
    Output("features_in_image", "", IBVS, "Whether every feature stayed inside the image on every measured step."),
    Output(
        "camera_available_fraction",
        "1",
        "stereo pair",
        "Per camera, the fraction of steps at which it saw the rods (the occlusion schedule).",
    ),
    Output("theorem1", "", ALL, "Theorem 1's check of the run's moves (the keys below)."),
    Output("theorem1.applies", "", ALL, "False where the run moved on the estimate, not by the paper's law."),
    Output("theorem1.reason", "", "where the check does not apply or hold", "Why, in one sentence."),
    Output("theorem1.holds", "", ALL, "Whether blocks of N consecutive views span the pose space."),
    Output("theorem1.block_length", "looks", ALL, "The smallest such N (null: none up to half the steps)."),
    Output(
        "theorem1.min_margin",
        "1",
        ALL,
        "The smallest block margin: the least singular value of a block's stacked row-space bases.",
    ),
    Output("theorem1.margin_tolerance", "1", ALL, "A margin below this spans only numerically (1e-6)."),
    Output("theorem1.blocks", "", ALL, "The blocks of N steps checked."),
    Output("theorem1.steps_checked", "looks", ALL, "The steps whose Jacobians were checked."),
    Output("theorem1.view_rank", "", ALL, "The largest rank of one step's Jacobian."),
    Output("theorem1.moves_by_paper_law", "moves", ESTIMATING, "Moves made by dP = -lam pinv(J) E."),
    Output("theorem1.moves_on_estimate", "moves", ESTIMATING, "Moves made on the estimate, dP = -lam P_hat."),
    Output("theorem1.insertion_pushes", "moves", f"{ESTIMATING}, {CELL}", "The insertion's open-loop pushes."),
    Output("estimator", "", ESTIMATING, "What the multi-view estimate did (the keys below)."),
    Output("estimator.first_confident_step", "look", ESTIMATING, "The first step at which it was confident."),
    Output("estimator.inconsistent_images", "images", ESTIMATING, "Images the innovation test found inconsistent."),
    Output(
        "estimator.final_covariance_trace",
        "1",
        ESTIMATING,
        "The trace of P's covariance weighted into squared stop tolerances, at the end.",
    ),
    Output("estimator.final_estimate_error", "m, 1", ESTIMATING, "P_hat - P at the end, in the pose's order."),
    Output("estimator.moves_by_paper_law", "moves", ESTIMATING, "As theorem1's."),
    Output("estimator.moves_on_estimate", "moves", ESTIMATING, "As theorem1's."),
    Output("estimator.insertion_pushes", "moves", f"{ESTIMATING}, {CELL}", "As theorem1's."),
    Output("inserted", "", CELL, "The plant's rod end reached `task.insertion_depth` with its axis inside the bore."),
    Output(
        "jammed",
        "",
        CELL,
        "The insertion stopped advancing while pressing (the vision push), or its force rule gave up.",
    ),
    Output("insertion_step", "look", CELL, "The step at which the insertion stage began (null: never)."),
    Output("insertion_control", "", CELL, "`task.insertion_control`: vision or force."),
    Output("insertion_depth_mm", "mm", CELL, "How deep the rod's end is in the pipe at the end."),
    Output("max_axis_offset_mm", "mm", CELL, "The largest offset of the rod's axis from the pipe's, inside it."),
    Output("clearance_mm", "mm", CELL, "The bore's radius less the rod's."),
    Output(
        "inserted_axis_offset_limit_mm",
        "mm",
        CELL,
        "The offset up to which the rod counts as inserted: the clearance plus the polygonal bore's corners "
        "and the contact's compliance (0.3 mm).",
    ),
    Output("first_contact_step", "look", CELL, "The first step with a contact between the robot and the world."),
    Output("contact_steps", "looks", CELL, "Steps with a contact."),
    Output(
        "max_contact_force_n",
        "N",
        CELL,
        "The largest, over the run, of the sum of the contact force magnitudes over the robot's contact "
        "pairs (not a net force: a touch of several overlapping pieces counts each).",
    ),
    Output(
        "max_net_contact_force_n",
        "N",
        CELL,
        "The largest magnitude of the net contact force on the robot (what the wrist senses, less the tool's "
        "inertia), over every plant step.",
    ),
    Output("max_single_contact_force_n", "N", CELL, "The largest force of one contact on the robot."),
    Output(
        "max_wrist_net_difference_n",
        "N",
        CELL,
        "The largest | |wrist F| - |net contact force| | over the plant steps: the wrist's inertia error (and "
        "contacts on the arm's links, which it does not see).",
    ),
    Output("max_wrist_force_n", "N", CELL, "The largest |F| the wrist's force-torque sensor read."),
    Output("max_wrist_torque_nm", "N m", CELL, "The largest |M| about the rod's end the wrist's sensor read."),
    Output("max_force_n", "N", CELL, "`task.max_force_n`, the force limit."),
    Output("force_limit_exceeded", "", CELL, "max_wrist_force_n above max_force_n."),
    Output("final_pipe_top_distance_m", "m", CELL, "The rod's end from the centre of the pipe's upper end."),
    Output("renders", "images", CELL, "The camera's renders the loop took (one a look)."),
    Output("figure_renders", "images", CELL, "The extra renders the figures took (0 with --no-figures)."),
    Output(
        "max_settling_error_rad", "rad", CELL, "The largest arm joint error from its command when an image was taken."
    ),
    Output("max_settling_error_mm", "mm", CELL, "The largest distance of the rod's end from its target at an image."),
    Output("max_table_settling_error_rad", "rad", CELL, "The largest turntable error from its command."),
    Output("unsettled_images", "images", CELL, "Images taken before the arm and the table had settled."),
    Output("ik_failures", "", CELL, "Moves the inverse kinematics could not reach (the arm held)."),
    Output("joint_limit_failures", "", CELL, "Moves refused at a joint limit."),
    Output("min_joint_limit_margin_rad", "rad", CELL, "The closest approach of a joint to its limit."),
    Output("nearest_limit_joint", "", CELL, "The joint of that approach."),
]

TRAJECTORY = [
    Output("step", "look", ALL, "The step j (row 0: the start)."),
    Output("theta", "rad", "turntable camera", "The true camera angle at step j."),
    Output("theta_<i>", "rad", "fixed cameras", "Camera i's angle on the circle."),
    Output("E_<label>", "px; 1 for slopes", ALL, "The image error at step j (IBVS: normalised coordinates)."),
    Output("E_<label>_<i>", "px; 1 for slopes", "fixed cameras", "Camera i's image error."),
    Output("P_<label>", "m, 1, rad", ALL, "The true pose error at step j."),
    Output("dP_<label>", "m, 1, rad", ALL, "The move made after image j."),
    Output("camera_step", "rad", "turntable camera", "The camera step commanded after image j."),
    Output("valid", "0/1", ALL, "Whether the image measured the task."),
    Output("valid_<i>", "0/1", "fixed cameras", "Whether camera i measured."),
    Output("block_margin", "1", "where Theorem 1 applies", "The margin of the Theorem 1 block that holds step j."),
    Output("theta_commanded", "rad", "camera.step_error > 0", "The angle the controllers believed (commanded)."),
    Output("Phat_<label>", "m, 1", ESTIMATING, "The estimate of P after image j."),
    Output("covariance_trace", "1", ESTIMATING, "The estimate's spread (as estimator.final_covariance_trace)."),
    Output("innovation", "1", ESTIMATING, "The innovation test's statistic of image j."),
    Output("consistent", "0/1", ESTIMATING, "Whether image j passed the innovation test."),
    Output("confident", "0/1", ESTIMATING, "Whether the estimate was confident after image j."),
    Output("law", "", ESTIMATING, "Which law moved the robot: 0 the paper's, 1 the estimate, 2 an insertion push."),
    Output("table_angle", "rad", CELL, "The turntable's measured angle."),
    Output("stage", "", CELL, "0 alignment, 1 insertion."),
    Output("depth_m", "m", CELL, "The rod's end below the pipe's upper end."),
    Output("axis_offset_m", "m", CELL, "The offset of the rod's axis from the pipe's."),
    Output("angle_deg", "deg", CELL, "The angle between the rod's axis and the pipe's."),
    Output("contact_force_n", "N", CELL, "As max_contact_force_n, the look's largest."),
    Output("net_contact_force_n", "N", CELL, "The look's largest |net contact force| on the robot."),
    Output("largest_contact_force_n", "N", CELL, "The look's largest single contact force on the robot."),
    Output("wrist_force_n", "N", CELL, "The wrist sensor's |F| at step j."),
    Output("wrist_torque_nm", "N m", CELL, "The wrist sensor's |M| at step j."),
    Output("compliance_phase", "", f"{CELL}, force-guided insertion", "The force rule's phase at step j."),
    Output("err_norm", "1", IBVS, "|e|, the normalised feature error's norm."),
    Output("vx", "m/s", IBVS, "The camera velocity command, linear x (vy, vz alike)."),
    Output("vy", "m/s", IBVS, "Linear y."),
    Output("vz", "m/s", IBVS, "Linear z."),
    Output("wx", "rad/s", IBVS, "Angular x (wy, wz alike)."),
    Output("wy", "rad/s", IBVS, "Angular y."),
    Output("wz", "rad/s", IBVS, "Angular z."),
    Output("camera_<label>_m", "m", IBVS, "The camera's position in the object frame (x, y, z)."),
    Output("u<i>_px", "px", IBVS, "Feature i's pixel column (task.principal_point, camera.f)."),
    Output("v<i>_px", "px", IBVS, "Feature i's pixel row."),
]

RESULTS = [
    Output("trial", "", ALL, "The trial's number (its draws are seeded by campaign seed and trial)."),
    Output("variant", "", ALL, "The variant's name."),
    Output("<path>", "the key's", ALL, "Each drawn `--set` path, with the value the run used."),
    Output("status", "", ALL, "ok (it ran), refused (the scenario refused the draw), crash, nan."),
    Output("converged", "0/1", ALL, "As summary.json's."),
    Output("looks", "looks", ALL, "summary.json's steps."),
    Output("final_position_error", "m", ALL, "The task's final position error (point: distance)."),
    Output("final_angle_error_deg", "deg", ROD, "As summary.json's."),
    Output("inserted", "0/1", CELL, "As summary.json's."),
    Output("jammed", "0/1", CELL, "As summary.json's."),
    Output("max_contact_force_n", "N", CELL, "As summary.json's."),
    Output("max_axis_offset_mm", "mm", CELL, "As summary.json's."),
    Output("wall_s", "s", ALL, "The run's wall time."),
    Output("error", "", "refused, crash", "The one-line error."),
    Output("floor", "looks", "point, rod", "The trial's information floor (blank beyond stop.max_steps)."),
    Output("max_wrist_force_n", "N", CELL, "As summary.json's."),
    Output("force_limit_exceeded", "0/1", CELL, "As summary.json's."),
    Output("joint_limit_failures", "", CELL, "As summary.json's."),
    Output("min_joint_limit_margin_rad", "rad", CELL, "As summary.json's."),
    Output("max_net_contact_force_n", "N", CELL, "As summary.json's."),
    Output("max_single_contact_force_n", "N", CELL, "As summary.json's."),
    Output("warnings", "", ALL, "The run's own warnings, joined by ` | `."),
]


def summary_keys(summary: dict) -> list:
    """The dotted keys of a written ``summary.json`` that this reference describes (``theorem1.*``,
    ``estimator.*``; ``scenario``, the resolved scenario, is the scenario reference's)."""
    keys = []
    for key, value in summary.items():
        if key == "scenario":
            continue
        keys.append(key)
        if isinstance(value, dict):
            keys += [f"{key}.{inner}" for inner in value]
    return keys


def described(outputs: list, written: str):
    """The :class:`Output` of ``outputs`` that describes ``written``, else None."""
    return next((output for output in outputs if output.matches(written)), None)


def _table(outputs):
    rows = ["| name | unit | written by | meaning |", "|---|---|---|---|"]
    for output in outputs:
        meaning = output.meaning.replace("|", "\\|")
        rows.append(f"| `{output.name}` | {output.unit} | {output.where} | {meaning} |")
    return "\n".join(rows)


def markdown() -> str:
    """The outputs reference as a Markdown page."""
    return (
        "\n\n".join(
            [
                "# Outputs reference",
                "Every key of `summary.json`, every column of `trajectory.csv` and of a campaign's "
                "`results.csv`, generated from `partial_servo.report.outputs_reference` and checked "
                "against what runs write (`tests/test_outputs_reference.py`). `scenario` in "
                "`summary.json` is the resolved scenario (the [scenario reference](scenario_reference.md)). "
                "`<label>`: one of the task's labels (error: `ix`, `iy`, `i_alpha`; pose: `X`, `Y`, `Z`, "
                "`dalpha`, `dbeta`; IBVS: `x1`, ..., `tx`, ...); `<i>`: a camera's or a feature's number from 1.",
                "## summary.json",
                _table(SUMMARY),
                "## trajectory.csv (one row per step)",
                _table(TRAJECTORY),
                "## results.csv (a campaign: one row per trial and variant)",
                _table(RESULTS),
            ]
        )
        + "\n"
    )
