"""The line the command line logs after a run's common one (converged, steps, travel), one per
task kind (:attr:`partial_servo.scenario.registry.TaskKind.summary_line`): each reads the keys
of its own kind's ``summary.json``."""


def position_line(summary: dict) -> str:
    """The rod tasks' (kinematic, stereo pair): the final position and angle errors."""
    return (
        f"final position error {1000 * summary['final_position_error_m']:.3g} mm, "
        f"angle error {summary['final_angle_error_deg']:.3g} deg"
    )


def distance_line(summary: dict) -> str:
    """The point task's: the final distance to the goal."""
    return f"final distance to the goal {1000 * summary['final_distance']:.3g} mm"


def camera_pose_line(summary: dict) -> str:
    """The IBVS task's: the final camera pose error."""
    return (
        f"final camera pose error {1000 * summary['final_translation_error_m']:.3g} mm, "
        f"{1000 * summary['final_rotation_error_rad']:.3g} mrad"
    )


def insertion_line(summary: dict) -> str:
    """The robot cell's: inserted or not, the depth, the largest offset of the rod's axis from the
    pipe's inside it against the clearance, and what the run counts as inserted (the clearance
    plus the bore's tolerance: the bore is a 16-gon, its corners 0.14 mm further out than its
    flats, and the contact is compliant; :data:`partial_servo.cell.outcome.BORE_TOLERANCE`)."""
    return (
        f"inserted: {summary['inserted']} (insertion started at step {summary['insertion_step']}), "
        f"depth {summary['insertion_depth_mm']:.1f} mm, max axis offset {summary['max_axis_offset_mm']:.3f} mm "
        f"(clearance {summary['clearance_mm']:.3g} mm; inserted counts up to "
        f"{summary['inserted_axis_offset_limit_mm']:.3g} mm: the polygonal bore's corners and the contact's "
        f"compliance), {summary['renders']} renders, real-time factor {summary['real_time_factor']:.1f}"
    )
