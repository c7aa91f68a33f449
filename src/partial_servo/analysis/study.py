"""The stability study behind ``partial-servo analyse``: one scenario, pose and camera angle.

Computation only: :func:`analyse` returns the plain-JSON result and the region arrays; writing
them (analysis.json and the figures) is :func:`partial_servo.report.outputs.write_analysis`'s.
"""

import numpy as np
from tqdm import tqdm

from partial_servo.analysis import appendix_a
from partial_servo.analysis.calibration import axis_offset_study, calibration_study
from partial_servo.analysis.cycle import CycleAnalyser, policy_angles
from partial_servo.analysis.estimating import estimating_study
from partial_servo.analysis.floor import floor_summary
from partial_servo.analysis.linearization import FixedCameraLinearizer, one_period_jacobian
from partial_servo.analysis.numpy_loop import twin_tasks
from partial_servo.analysis.theorem1 import run_report
from partial_servo.diagrams.kinematic import build_kinematic_diagram
from partial_servo.maths.camera_policies import POLICIES
from partial_servo.maths.jacobians import pinv
from partial_servo.maths.tasks import ROD_3D
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, variant
from partial_servo.scenario.registry import controllers

# The tasks the study covers: one turntable camera and the kinematic robot (the fixed-camera
# diagram that is linearised exists for these only).


def cycle_policies(task):
    """The camera policies compared in the cycle study for ``task`` (a scenario's task block):
    all of them, but time sharing only where the task has more than one subtask to share."""
    return tuple(name for name in POLICIES if name != "time_sharing" or len(task.maths.subtasks) > 1)


def paper_policy(task):
    """The paper's camera policy of the task: time sharing with subtasks, the paper's rule without."""
    return "time_sharing" if len(task.maths.subtasks) > 1 else "paper"


def parse_pose(text, task):
    """ "a,b,c,..." -> pose error of the task's size (``task``: the scenario's task block);
    ScenarioError otherwise."""
    size = task.maths.pose_size
    try:
        pose = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ScenarioError(f"--pose {text!r}: expected comma-separated numbers") from None
    if pose.size != size or not np.all(np.isfinite(pose)):
        raise ScenarioError(
            f"--pose needs {size} finite numbers for the {task.label} ({', '.join(task.maths.pose_labels)})"
        )
    return pose


def _eig_lists(matrix):
    eig = np.linalg.eigvals(matrix)
    order = np.lexsort((np.imag(eig), np.real(eig)))
    eig = eig[order]
    return [float(v) for v in np.real(eig)], [float(v) for v in np.imag(eig)]


def operating_point_analysis(scenario, pose, theta):
    """The output contract's matrices at (pose, theta)."""
    task, camera, controller = scenario.task, scenario.camera, scenario.controller
    linearizer = FixedCameraLinearizer(scenario)
    A = linearizer.A(theta, pose)
    A_ad = linearizer.A_autodiff(theta, pose)
    J_weak = appendix_a.controller_jacobian(scenario, theta)
    J_meas = appendix_a.measurement_jacobian(scenario, pose, theta, camera.measurement)
    J_pers = appendix_a.measurement_jacobian(scenario, pose, theta, "perspective")
    pinv_weak = pinv(J_weak, controller.rank_tolerance)
    M = J_pers @ pinv_weak
    eig_M, eig_M_imag = _eig_lists(M)
    eig_A, eig_A_imag = _eig_lists(A)
    expected_A = np.eye(A.shape[0]) - controller.lam * pinv_weak @ J_meas
    result = {
        "task": task.maths.name,
        "task_title": task.maths.title or task.maths.name,
        "theta": float(theta),
        "pose": [float(v) for v in pose],
        "r": float(camera.r),
        "f": float(camera.f),
        "lam": float(controller.lam),
        "measurement": camera.measurement,
        "J_weak": J_weak.tolist(),
        "J_pers": J_pers.tolist(),
        "Jpers_pinvJweak": M.tolist(),
        "eig_Jpers_pinvJweak": eig_M,
        "eig_Jpers_pinvJweak_imag": eig_M_imag,
        "A": A.tolist(),
        "eig_A": eig_A,
        "eig_A_imag": eig_A_imag,
        "checks": {
            "A_linearize_vs_autodiff_max_abs": float(np.max(np.abs(A - A_ad))),
            "A_vs_I_minus_lam_pinvJweak_Jmeas_max_abs": float(np.max(np.abs(A - expected_A))),
        },
    }
    if task.maths is ROD_3D:  # Appendix A is the rod task's perspective analysis
        w_H, w_J = appendix_a.depths(scenario, pose, theta)
        closed = appendix_a.perspective_jacobian_closed_form(scenario, pose, theta)
        result.update({"alpha_d": float(task.alpha_d), "beta_d": float(task.beta_d)})
        result["appendix_a"] = {
            "w_H": w_H,
            "w_J": w_J,
            "predicted_eigenvalues": sorted(appendix_a.predicted_eigenvalues(scenario, pose, theta).tolist()),
            "J_pers_closed_form_vs_autodiff_max_abs": float(np.max(np.abs(closed - J_pers))),
            "a12": float(M[0, 1]),
            "a22": float(M[1, 1]),
            "seed_printed_a22": float(camera.r / w_H * (1.0 - (task.goal_pose() + pose)[1] / w_H)),
        }
    return result


def full_diagram_check(scenario, theta):
    """The one-period map of the whole kinematic diagram (robot, turntable, policy memory) at
    the goal by the AD route; its robot block against the fixed-camera Linearize."""
    at_goal = variant(scenario, {"camera.theta0": float(theta), "task.p0": [0.0] * scenario.task.maths.pose_size})
    built = build_kinematic_diagram(at_goal, log=False)
    jacobian, _, blocks = one_period_jacobian(built.diagram, built.diagram.CreateDefaultContext())
    robot = dict(blocks)["robot"]
    A_fixed = FixedCameraLinearizer(scenario).A(theta)
    return {
        "state_blocks": {name: [s.start, s.stop] for name, s in blocks},
        "robot_block_vs_fixed_camera_max_abs": float(np.max(np.abs(jacobian[robot, robot] - A_fixed))),
    }


def cycle_study(scenario, steps=100, lams=None, camera_steps=None, progress=True):
    """Contraction per step of the camera cycle (weak perspective) for each policy of the task:
    against lam, against the camera step, at the scenario's lam; and the decay along the run."""
    weak = variant(scenario, {"camera.measurement": "weak"})
    analyser = CycleAnalyser(weak)
    lam, p0 = scenario.controller.lam, scenario.task.p0
    lams = np.round(np.arange(0.05, 2.2001, 0.05), 4) if lams is None else np.asarray(lams)
    camera_steps = np.round(np.arange(0.05, 1.0001, 0.05), 4) if camera_steps is None else np.asarray(camera_steps)
    result = {
        "steps": steps,
        "lam": lams.tolist(),
        "camera_step": camera_steps.tolist(),
        "against_lam": {},
        "against_camera_step": {},
        "at_scenario": {},
        "decay_along_run_against_lam": {},
        "decay_along_run_at_scenario": {},
    }
    for policy in tqdm(cycle_policies(scenario.task), desc="camera cycles", disable=not progress):
        angles = [policy_angles(weak, value, steps, policy) for value in lams]
        result["against_lam"][policy] = [analyser.contraction_per_step(a, value) for a, value in zip(angles, lams)]
        result["decay_along_run_against_lam"][policy] = [
            analyser.decay_along(a, value, p0) for a, value in zip(angles, lams)
        ]
        result["against_camera_step"][policy] = [
            analyser.contraction_per_step(policy_angles(weak, lam, steps, policy, step), lam) for step in camera_steps
        ]
        angles = policy_angles(weak, lam, steps, policy)
        result["at_scenario"][policy] = analyser.contraction_per_step(angles, lam)
        result["decay_along_run_at_scenario"][policy] = analyser.decay_along(angles, lam, p0)
    return result


def run_theorem1(scenario):
    """Theorem 1's spanning check on the controller's Jacobians of the scenario's run
    (:func:`partial_servo.analysis.theorem1.run_report`)."""
    return run_report(run(scenario))[0]


def region_study(scenario, theta, points=41):
    """Where J_pers pinv(J_weak) has positive eigenvalues: over (X, Z) for a raised, tilted rod,
    and over (height Y, tilt towards the camera) at X = Z = 0.

    Returns:
        {"theta", "xz_height_Y", "xz_tilt", "fraction_positive_xz" (plain JSON), "arrays":
        {"X", "Z", "xz", "w_H", "w_J", "heights", "tilts", "yt", "yt_w_J"} (numpy arrays)}.
    """
    r = scenario.camera.r
    X = np.linspace(-1.6 * r, 1.6 * r, points)
    Z = np.linspace(-1.6 * r, 1.6 * r, points)
    Y, tilt = 0.1, (0.0, 2.0)
    xz, w_H, w_J = appendix_a.decay_region(scenario, theta, X, Z, Y, tilt)
    heights = np.linspace(-0.5, 0.5, points)
    tilts = np.linspace(-3.0, 3.0, points)
    yt = np.full((points, points), np.nan)
    yt_w_J = np.zeros_like(yt)
    c, s = np.cos(theta), np.sin(theta)
    for i, y in enumerate(heights):
        for j, t in enumerate(tilts):
            # A tilt t along (s, -c) in (alpha, beta): alpha s - beta c = t + (alpha_d s - beta_d c).
            P = np.array([0.0, y, 0.0, t * s, -t * c])
            yt_w_J[i, j] = appendix_a.depths(scenario, P, theta)[1]
            try:
                yt[i, j] = np.min(np.real(appendix_a.pers_times_pinv_weak(scenario, P, theta)[1]))
            except appendix_a.AppendixAError:
                pass
    finite = xz[np.isfinite(xz)]
    return {
        "theta": theta,
        "xz_height_Y": Y,
        "xz_tilt": list(tilt),
        "fraction_positive_xz": float(np.mean(finite > 0)) if finite.size else 0.0,
        "arrays": {
            "X": X,
            "Z": Z,
            "xz": xz,
            "w_H": w_H,
            "w_J": w_J,
            "heights": heights,
            "tilts": tilts,
            "yt": yt,
            "yt_w_J": yt_w_J,
        },
    }


def analyse(scenario, pose=None, theta=None, quick=False, progress=True, compare=None):
    """Run the whole stability study of a point or rod scenario.

    Args:
        scenario: a validated PointTask or RodTask scenario.
        pose: the pose error of the operating point (default: the goal, zeros).
        theta: the camera angle of the operating point (default: camera.theta0).
        quick: coarser grids and fewer steps.
        progress: progress bars.
        compare: another point or rod scenario whose camera-cycle study is added (key
            ``compare_cycle``, with its ``task`` name) to be drawn beside this one's.

    For a fewest-looks scenario (the estimating controller or the active policy) ``result``
    also holds ``fewest_looks`` (:func:`partial_servo.analysis.estimating.estimating_study`:
    the linearised loop of the robot's pose and the estimator's state, with the estimating law
    and with the fallback), and the rest of the study is that of its fallback, the paper's
    controller with the paper's policy. ``result["information_floor"]``
    (:func:`partial_servo.analysis.floor.floor_summary`) is the fewest looks any estimator could
    need from the scenario's views, whatever its controller, for every task with the estimator's
    model, and ``{"applicable": false, "reason": ...}`` for the others.

    Returns:
        (result, region): ``result`` the plain-JSON dictionary of analysis.json (for the rod
        task its ``region`` entry is the region study's summary, without the arrays);
        ``region`` the full :func:`region_study` dictionary with its numpy ``arrays`` for the
        region figure (rod task), or None (point task).

    Raises:
        ScenarioError: for a task the study does not cover (the stereo pair, the robot cell), a
            scenario with the imperfect truth (``Scenario.imperfect_truth``), or one with the
            adaptive gain (``controller.gain: adaptive``).
    """
    for item in (scenario, compare):
        if item is not None and not item.kind.twin:
            raise ScenarioError(
                f"analyse covers the moving-camera kinematic tasks "
                f"({', '.join(twin_tasks())}); for the {item.task.label} use "
                f"simulate: its summary.json reports Theorem 1's spanning check on the run (the "
                f"'theorem1' entry) and trajectory.csv each step's block margin"
            )
        if item is not None and item.imperfect_truth:
            raise ScenarioError(
                f"analyse studies the paper's loop, whose truth is ideal; this scenario sets "
                f"{', '.join(item.imperfect_truth)}: set them to 0 here, and simulate (or a campaign) "
                "runs the imperfect truth"
            )
        if item is not None and item.controller.gain != "constant":
            raise ScenarioError(
                "analyse studies the paper's law with a constant gain; at the goal the adaptive gain is "
                f"its gain_at_zero ({item.controller.gain_at_zero:g}), so the linearisation there is "
                f"--set controller.gain=constant --set controller.lam={item.controller.gain_at_zero:g}; "
                "simulate (or a campaign) runs the adaptive gain itself"
            )
        if item is not None and controllers()[item.controller.name].system is not None:
            raise ScenarioError(
                f"analyse linearises the built-in controllers (jacobian, estimating), not controller.name: "
                f"{item.controller.name!r} (a user's Drake system); simulate runs it, and "
                f"analysis.linearization.FixedCameraLinearizer linearises it (docs/YOUR_OWN_CONTROLLER.md)"
            )
    floor = floor_summary(scenario)  # a property of the views, computed before the fallback's variant
    estimating = None
    if scenario.uses_estimator:
        # The fewest-looks loop: its own linearisation (robot pose and estimator state), then
        # the paper's study of its fallback, the paper's controller and policy.
        estimating = estimating_study(scenario)
        scenario = variant(scenario, {"controller.name": "jacobian", "policy.name": paper_policy(scenario.task)})
    pose = np.zeros(scenario.task.maths.pose_size) if pose is None else np.asarray(pose, dtype=float)
    theta = scenario.camera.theta0 if theta is None else float(theta)
    result = operating_point_analysis(scenario, pose, theta)
    if estimating is not None:
        result["fewest_looks"] = estimating  # the key of analysis.json, kept
    result["information_floor"] = floor
    result["full_diagram"] = full_diagram_check(scenario, theta)
    result["theorem1_default_run"] = run_theorem1(scenario)
    result["cycle"] = cycle_study(
        scenario,
        steps=40 if quick else 100,
        lams=[0.1, 0.3, 1.0, 1.9, 2.1] if quick else None,
        camera_steps=[0.1, 0.2, 0.5] if quick else None,
        progress=progress,
    )
    if compare is not None:
        result["compare_cycle"] = {
            "task": compare.task.maths.name,
            "task_title": compare.task.maths.title or compare.task.maths.name,
            **cycle_study(
                compare,
                steps=40 if quick else 100,
                lams=[0.1, 0.3, 1.0, 1.9, 2.1] if quick else None,
                camera_steps=[0.2],
                progress=progress,
            ),
        }
    ratios = [0.5, 1.0, 3.0, 6.0, 6.5, 6.9, 7.5] if not quick else [1.0, 6.0, 7.5]
    result["calibration"] = calibration_study(scenario, ratios, steps=200 if quick else 600)
    offset = 0.03 * scenario.camera.r / 0.35
    result["axis_offset"] = axis_offset_study(scenario, (offset, 0.0), np.linspace(0.0, 2 * np.pi, 25))
    region = None
    if scenario.task.maths is ROD_3D:
        region = region_study(scenario, theta, points=15 if quick else 41)
        result["region"] = {key: value for key, value in region.items() if key != "arrays"}
    return result, region
