"""``partial-servo analyse``: analysis.json and figures for one scenario, pose and camera angle."""

import json
import logging
import os
from dataclasses import replace

import numpy as np
from tqdm import tqdm

from partial_servo.analysis import appendix_a
from partial_servo.analysis.calibration import axis_offset_study, calibration_study
from partial_servo.analysis.cycle import CycleAnalyser, policy_angles
from partial_servo.analysis.linearization import FixedCameraLinearizer, one_period_jacobian
from partial_servo.analysis.theorem1 import theorem1_report
from partial_servo.jacobians import pinv
from partial_servo.kinematic_diagram import build_kinematic_diagram
from partial_servo.scenario import POSE_SIZES, ScenarioError, goal_pose
from partial_servo.simulation import controller_jacobians, run_scenario

_logger = logging.getLogger(__name__)

POLICIES_BY_TASK = {"point_2d": ("paper", "fixed_rotation", "static"),
                    "rod_3d": ("paper", "time_sharing", "fixed_rotation", "static")}


def parse_pose(text, task):
    """"a,b,c,..." -> pose error of the task's size; ScenarioError otherwise."""
    try:
        pose = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise ScenarioError(f"--pose {text!r}: expected comma-separated numbers")
    if pose.size != POSE_SIZES[task] or not np.all(np.isfinite(pose)):
        raise ScenarioError(f"--pose needs {POSE_SIZES[task]} finite numbers for task {task}")
    return pose


def _eig_lists(matrix):
    eig = np.linalg.eigvals(matrix)
    order = np.lexsort((np.imag(eig), np.real(eig)))
    eig = eig[order]
    return [float(v) for v in np.real(eig)], [float(v) for v in np.imag(eig)]


def operating_point_analysis(scenario, pose, theta):
    """The output contract's matrices at (pose, theta)."""
    linearizer = FixedCameraLinearizer(scenario)
    A = linearizer.A(theta, pose)
    A_ad = linearizer.A_autodiff(theta, pose)
    J_weak = appendix_a.controller_jacobian(scenario, theta)
    J_meas = appendix_a.measurement_jacobian(scenario, pose, theta, scenario.measurement)
    J_pers = appendix_a.measurement_jacobian(scenario, pose, theta, "perspective")
    M = J_pers @ pinv(J_weak, scenario.rank_tolerance)
    eig_M, eig_M_imag = _eig_lists(M)
    eig_A, eig_A_imag = _eig_lists(A)
    expected_A = np.eye(A.shape[0]) - scenario.lam * pinv(J_weak, scenario.rank_tolerance) @ J_meas
    result = {
        "task": scenario.task, "theta": float(theta), "pose": [float(v) for v in pose],
        "r": scenario.r, "f": scenario.f, "lam": scenario.lam, "measurement": scenario.measurement,
        "J_weak": J_weak.tolist(), "J_pers": J_pers.tolist(),
        "Jpers_pinvJweak": M.tolist(),
        "eig_Jpers_pinvJweak": eig_M, "eig_Jpers_pinvJweak_imag": eig_M_imag,
        "A": A.tolist(), "eig_A": eig_A, "eig_A_imag": eig_A_imag,
        "checks": {
            "A_linearize_vs_autodiff_max_abs": float(np.max(np.abs(A - A_ad))),
            "A_vs_I_minus_lam_pinvJweak_Jmeas_max_abs": float(np.max(np.abs(A - expected_A))),
        },
    }
    if scenario.task == "rod_3d":
        w_H, w_J = appendix_a.depths(scenario, pose, theta)
        closed = appendix_a.perspective_jacobian_closed_form(scenario, pose, theta)
        result.update({"alpha_d": scenario.alpha_d, "beta_d": scenario.beta_d})
        result["appendix_a"] = {
            "w_H": w_H, "w_J": w_J,
            "predicted_eigenvalues": sorted(appendix_a.predicted_eigenvalues(scenario, pose, theta).tolist()),
            "J_pers_closed_form_vs_autodiff_max_abs": float(np.max(np.abs(closed - J_pers))),
            "a12": float(M[0, 1]), "a22": float(M[1, 1]),
            "seed_printed_a22": float(scenario.r / w_H * (1.0 - (goal_pose(scenario) + pose)[1] / w_H)),
        }
    return result


def full_diagram_check(scenario, theta):
    """The one-period map of the whole kinematic diagram (robot, turntable, policy memory) at
    the goal by the AD route; its robot block against the fixed-camera Linearize."""
    built = build_kinematic_diagram(replace(scenario, theta0=float(theta), p0=[0.0] * len(scenario.p0)), log=False)
    jacobian, _, blocks = one_period_jacobian(built.diagram, built.diagram.CreateDefaultContext())
    robot = dict(blocks)["robot"]
    A_fixed = FixedCameraLinearizer(scenario).A(theta)
    return {"state_blocks": {name: [s.start, s.stop] for name, s in blocks},
            "robot_block_vs_fixed_camera_max_abs": float(np.max(np.abs(jacobian[robot, robot] - A_fixed)))}


def cycle_study(scenario, steps=100, lams=None, camera_steps=None, progress=True):
    analyser = CycleAnalyser(replace(scenario, measurement="weak"))
    lams = np.round(np.arange(0.05, 2.2001, 0.05), 4) if lams is None else np.asarray(lams)
    camera_steps = np.round(np.arange(0.05, 1.0001, 0.05), 4) if camera_steps is None else np.asarray(camera_steps)
    policies = POLICIES_BY_TASK[scenario.task]
    result = {"steps": steps, "lam": lams.tolist(), "camera_step": camera_steps.tolist(),
              "against_lam": {}, "against_camera_step": {}, "at_scenario": {},
              "decay_along_run_against_lam": {}, "decay_along_run_at_scenario": {}}
    weak = replace(scenario, measurement="weak")
    for policy in tqdm(policies, desc="camera cycles", disable=not progress):
        angles = [policy_angles(weak, lam, steps, policy) for lam in lams]
        result["against_lam"][policy] = [analyser.contraction_per_step(a, lam) for a, lam in zip(angles, lams)]
        result["decay_along_run_against_lam"][policy] = [
            analyser.decay_along(a, lam, scenario.p0) for a, lam in zip(angles, lams)]
        result["against_camera_step"][policy] = [
            analyser.contraction_per_step(policy_angles(weak, scenario.lam, steps, policy, step), scenario.lam)
            for step in camera_steps]
        angles = policy_angles(weak, scenario.lam, steps, policy)
        result["at_scenario"][policy] = analyser.contraction_per_step(angles, scenario.lam)
        result["decay_along_run_at_scenario"][policy] = analyser.decay_along(angles, scenario.lam, scenario.p0)
    return result


def run_theorem1(scenario):
    record = run_scenario(scenario)
    return theorem1_report(controller_jacobians(record), POSE_SIZES[scenario.task])


def analyse(scenario, pose=None, theta=None, out_dir=None, quick=False, progress=True, compare=None):
    """Run the whole analysis; write analysis.json and figures to out_dir when given.

    ``compare``: another moving-camera scenario whose camera-cycle study is added (key
    ``compare_cycle``) and drawn beside this one's in cycle_lambda.png.
    """
    for item in (scenario, compare):
        if item is not None and item.task not in POLICIES_BY_TASK:
            raise ScenarioError(f"analyse covers the moving-camera tasks ({', '.join(POLICIES_BY_TASK)}); "
                                f"for {item.task} use simulate, whose summary.json reports Theorem 1")
    pose = np.zeros(POSE_SIZES[scenario.task]) if pose is None else np.asarray(pose, dtype=float)
    theta = scenario.theta0 if theta is None else float(theta)
    result = operating_point_analysis(scenario, pose, theta)
    result["full_diagram"] = full_diagram_check(scenario, theta)
    result["theorem1_default_run"] = run_theorem1(scenario)
    result["cycle"] = cycle_study(scenario, steps=40 if quick else 100,
                                  lams=[0.1, 0.3, 1.0, 1.9, 2.1] if quick else None,
                                  camera_steps=[0.1, 0.2, 0.5] if quick else None, progress=progress)
    if compare is not None:
        result["compare_cycle"] = {"task": compare.task, **cycle_study(
            compare, steps=40 if quick else 100, lams=[0.1, 0.3, 1.0, 1.9, 2.1] if quick else None,
            camera_steps=[0.2], progress=progress)}
    ratios = [0.5, 1.0, 3.0, 6.0, 6.5, 6.9, 7.5] if not quick else [1.0, 6.0, 7.5]
    result["calibration"] = calibration_study(scenario, ratios, steps=200 if quick else 600)
    offset = 0.03 * scenario.r / 0.35
    result["axis_offset"] = axis_offset_study(scenario, (offset, 0.0), np.linspace(0.0, 2 * np.pi, 25))
    region = None
    if scenario.task == "rod_3d":
        region = region_study(scenario, theta, points=15 if quick else 41)
        result["region"] = {key: value for key, value in region.items() if key != "arrays"}
    if out_dir:
        write_analysis(result, region, out_dir)
    return result


def region_study(scenario, theta, points=41):
    """Where J_pers pinv(J_weak) has positive eigenvalues: over (X, Z) for a raised, tilted rod,
    and over (height Y, tilt towards the camera) at X = Z = 0."""
    r = scenario.r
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
    return {"theta": theta, "xz_height_Y": Y, "xz_tilt": list(tilt),
            "fraction_positive_xz": float(np.mean(finite > 0)) if finite.size else 0.0,
            "arrays": {"X": X, "Z": Z, "xz": xz, "w_H": w_H, "w_J": w_J, "heights": heights,
                       "tilts": tilts, "yt": yt, "yt_w_J": yt_w_J}}


def write_analysis(result, region, out_dir):
    from partial_servo.analysis.figures import (plot_calibration, plot_cycle_camera_step,
                                                plot_cycle_lambda, plot_region)
    from partial_servo.outputs import save_figure
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "analysis.json"), "w", encoding="utf-8") as stream:
        json.dump(result, stream, indent=2)
    cycles = {result["task"]: result["cycle"]}
    if "compare_cycle" in result:
        cycles = {result["compare_cycle"]["task"]: result["compare_cycle"], **cycles}
    save_figure(plot_cycle_lambda(cycles), os.path.join(out_dir, "cycle_lambda.png"))
    save_figure(plot_cycle_camera_step(result["cycle"], result["task"]), os.path.join(out_dir, "cycle_camera_step.png"))
    save_figure(plot_calibration(result["calibration"]), os.path.join(out_dir, "calibration.png"))
    if region is not None:
        save_figure(plot_region(region, result["r"]), os.path.join(out_dir, "region.png"))
    _logger.info("wrote %s", out_dir)
