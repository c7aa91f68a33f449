"""The cell's arm and its joint limits: the task's null space (the rod's spin), the tilted tool,
and the joint-limit avoidance in the IK (task.joint_limits)."""

import numpy as np
import pytest

from conftest import home, scenario_path
from partial_servo.cell.arm_kinematics import ArmKinematics, JointLimitAvoidance
from partial_servo.cell.cell_models import control_plant
from partial_servo.cli import main
from partial_servo.maths.redundancy import classical_projector, joint_limit_margins
from partial_servo.pipeline import run
from partial_servo.scenario import load_scenario, variant

# A start of diagrams/campaigns/joint_limits.yaml whose minimum-norm joints put joint 5 0.06 rad
# from its limit with the tilted tool.
NEAR_LIMIT = [0.0405438383, 0.1056105042, -0.0133648396, 0.7052220157, -0.2888344165]


@pytest.fixture(scope="module")
def base():
    return load_scenario(scenario_path("rod_insertion.yaml"))


NOMINAL_ARM = home(load_scenario(scenario_path("rod_insertion.yaml")))


def kinematics(scenario, avoidance=None):
    return ArmKinematics(*control_plant(scenario), (0.0, 0.0, scenario.task.pipe_top_height), avoidance=avoidance)


def test_the_straight_tools_spare_freedom_is_joint_6_alone(base):
    # The rod lies on joint 6's axis, its end on it: J's sixth column is zero and the null space
    # of the 5-D task is joint 6 (so no other joint's limit can be helped by it).
    arm = kinematics(base)
    for q in (NOMINAL_ARM, NOMINAL_ARM + np.array([0.3, -0.2, 0.1, 0.5, -0.3, 1.0])):
        J = arm.task_jacobian(q)
        assert np.max(np.abs(J[:, 5])) < 1e-15
        np.testing.assert_allclose(classical_projector(J), np.diag([0, 0, 0, 0, 0, 1.0]), atol=1e-12)


def test_the_tilted_tools_spin_moves_the_wrist(base):
    tilted = variant(base, {"task.tool_tilt": 0.5})
    arm = kinematics(tilted)
    q = arm.solve(NOMINAL_ARM, tilted.task.initial_pose(), max_iterations=200).q
    P = classical_projector(arm.task_jacobian(q))
    spin = np.linalg.eigh(P)[1][:, -1]
    assert np.linalg.matrix_rank(P, tol=1e-9) == 1
    assert abs(spin[4]) > 0.3 and abs(spin[5]) > 0.3  # joint 5 with joint 6 (and a little of 2, 3)
    # The rod's axis is 0.5 rad from the flange's x axis, the tip 0.13 m along it.
    tip, axis = arm.tip_and_axis_W(q)
    flange = arm.plant.GetBodyByName("link6").body_frame()
    X_WE = arm.plant.CalcRelativeTransform(arm.context, arm.plant.world_frame(), flange)
    x_E = X_WE.rotation().matrix()[:, 0]
    assert np.degrees(np.arccos(x_E @ axis)) == pytest.approx(np.degrees(0.5), abs=1e-9)
    assert np.linalg.norm(tip - X_WE.translation()) == pytest.approx(0.13, abs=1e-12)


def test_the_ik_keeps_a_joint_out_of_its_zone_with_the_same_rod_pose(base):
    tilted = variant(base, {"task.tool_tilt": 0.5, "task.p0": NEAR_LIMIT})
    target = tilted.task.initial_pose()
    plain = kinematics(tilted).solve(NOMINAL_ARM, target, max_iterations=200)
    arm = kinematics(tilted, JointLimitAvoidance(activation=0.1, gain=0.5))
    avoided = arm.solve(NOMINAL_ARM, target, max_iterations=200)
    assert plain.success and avoided.success
    margins = joint_limit_margins(plain.q, arm.lower, arm.upper)
    assert margins.min() < 0.07 and np.argmin(margins) == 4  # joint 5, 2.14 of 2.2 rad
    edge = 0.1 * (arm.upper - arm.lower)  # the activation zone's depth, 0.44 rad for joint 5
    assert np.all(joint_limit_margins(avoided.q, arm.lower, arm.upper) > edge - 1e-5)
    np.testing.assert_allclose(arm.task(avoided.q), target, atol=1e-7)  # the same rod pose


def test_a_tilted_tool_run_with_the_avoidance_inserts_away_from_the_limits(base):
    scenario = variant(base, {"task.tool_tilt": 0.5, "task.joint_limits.avoid": True})
    record = run(scenario, progress=False)
    summary = record.summary
    assert summary["inserted"] and summary["joint_limit_failures"] == 0
    assert summary["min_joint_limit_margin_rad"] > 0.43  # joint 5's zone edge is 0.44 rad in
    assert summary["nearest_limit_joint"] == "joint5"


def test_the_straight_tool_with_the_avoidance_is_the_same_run(base):
    # Its null space (joint 6) cannot move joint 5: the run is the one without, to round-off.
    plain = run(base, progress=False)
    avoided = run(variant(base, {"task.joint_limits.avoid": True}), progress=False)
    assert plain.steps == avoided.steps
    np.testing.assert_allclose(avoided.extra["q_arm"], plain.extra["q_arm"], atol=1e-9)
    assert plain.summary["min_joint_limit_margin_rad"] == pytest.approx(
        avoided.summary["min_joint_limit_margin_rad"], abs=1e-9
    )


@pytest.mark.parametrize(
    "override, message",
    [
        ("task.tool_tilt=1.5", "task.tool_tilt must lie in \\[0, 1\\]; got 1.5"),
        ("task.joint_limits.activation=0.5", "task.joint_limits.activation must lie in \\(0, 0.5\\)"),
        ("task.joint_limits.gain=0", "task.joint_limits.gain must lie in \\(0, 1\\]"),
        ("task.joint_limits.avoid=3", "task.joint_limits.avoid"),
    ],
)
def test_bad_joint_limit_keys_are_one_clear_line(override, message, capsys):
    assert main(["simulate", scenario_path("rod_insertion.yaml"), "--set", override]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert __import__("re").search(message, err), err


def test_the_campaign_report_counts_joint_limit_failures_and_margins(tmp_path):
    from partial_servo.report.campaign_report import NEAR_LIMIT_RAD, plot_joint_limits, variant_statistics

    def row(margin, failures, status="ok"):
        return {
            "status": status,
            "converged": "1",
            "looks": "40",
            "floor": "",
            "min_joint_limit_margin_rad": "" if status == "refused" else repr(margin),
            "joint_limit_failures": "" if status == "refused" else str(failures),
        }

    rows = [row(0.01, 2), row(0.3, 0), row(0.2, 0), row(0.0, 0, "refused")]
    stats = variant_statistics(rows)["joint_limits"]
    assert stats["runs_with_failures"] == 1 and stats["failures"] == 2
    assert stats["margin_min_rad"] == 0.01 and stats["margin_median_rad"] == 0.2
    assert stats["runs_within_near_limit"] == 1 and NEAR_LIMIT_RAD == 0.05
    # The kinematic tasks have no joints: no entry.
    assert "joint_limits" not in variant_statistics([{**rows[1], "min_joint_limit_margin_rad": ""}])
    figure = plot_joint_limits({"before": rows, "after": rows[1:]})
    assert "joint-limit failures in 1 of 3 runs" in figure.axes[0].get_legend().get_texts()[0].get_text()


def test_an_ik_solve_stopped_by_a_joint_limit_says_so(base):
    # A rod pose whose joints lie 0.1 rad beyond joint 5's limit: the solve ends clamped there.
    arm = kinematics(base)
    beyond = NOMINAL_ARM + np.array([0.0, 0.0, 0.0, 0.0, 0.4, 0.0])  # joint 5 at 2.3 > 2.2
    result = arm.solve(NOMINAL_ARM, arm.task(beyond), max_iterations=50)
    assert not result.success and result.reason == "joint limit"
    np.testing.assert_array_equal(result.q, NOMINAL_ARM)  # the seed back, as for any failure


SEVEN = load_scenario(scenario_path("rod_insertion_7dof.yaml"))
TURNED = ["task.base_yaw=2.95", "task.station.arm.home=[-2.893, 0.858, 0.0, 1.722, 0.0, 0.562, 0.0]"]


def test_the_seven_joint_arms_null_space_is_the_spin_and_the_elbow():
    # The 5-D rod task on 7 joints leaves two free directions: joint 7 alone (the rod's spin about
    # its own axis, on which its end lies) and the elbow's self-motion, which moves the elbow with
    # the rod's end and direction fixed. At the planar elbow-up posture with the rod pointing down
    # (the home) the self-motion moves the roll joints 1, 3, 5 only: the pitch joints 2, 4, 6 are
    # at their extremum over it (docs/ROBOT_CELL.md), so no null-space motion relieves their limits.
    arm = kinematics(SEVEN)
    target = np.concatenate([arm.task(home(SEVEN))[:3], [0.0, 0.0]])  # the rod's end at home, pointing down
    q = arm.solve(home(SEVEN), target, max_iterations=200).q
    np.testing.assert_allclose(q[[2, 4]], [0.0, 0.0], atol=1e-9)  # planar: no upper-arm or forearm roll
    J = arm.task_jacobian(q)
    assert np.linalg.matrix_rank(J, tol=1e-9) == 5 and np.max(np.abs(J[:, 6])) < 1e-12
    P = classical_projector(J)
    values, vectors = np.linalg.eigh(P)
    null = vectors[:, values > 0.5]
    assert null.shape[1] == 2
    elbow = null[:, np.argmin(np.abs(null[6]))]  # the null vector without the spin
    elbow = elbow - (elbow @ np.eye(7)[6]) * np.eye(7)[6]
    elbow /= np.linalg.norm(elbow)
    np.testing.assert_allclose(J @ elbow, np.zeros(5), atol=1e-12)
    assert np.max(np.abs(elbow[[1, 3, 5]])) < 1e-6 and np.min(np.abs(elbow[[0, 2, 4]])) > 0.1
    # It moves the elbow (joint 4's origin) by a finite amount per radian of it.
    plant, context = arm.plant, arm.context
    elbow_frame = plant.GetBodyByName("link4").body_frame()

    def elbow_at(qq):
        arm.tip_and_axis_W(qq)
        return elbow_frame.CalcPoseInWorld(context).translation()

    h = 1e-5
    speed = np.linalg.norm(elbow_at(q + h * elbow) - elbow_at(q - h * elbow)) / (2 * h)
    assert speed > 0.05  # [m/rad]


def test_the_elbow_relieves_joint_1_of_the_turned_seven_joint_arm_with_the_same_rod_pose():
    turned = load_scenario(scenario_path("rod_insertion_7dof.yaml"), TURNED)
    target = turned.task.goal_pose() + np.array([0.07, 0.08, 0.01, 0.3, 0.05])
    plain = kinematics(turned).solve(home(turned), target, max_iterations=300)
    arm = kinematics(turned, JointLimitAvoidance(activation=0.1, gain=0.5))
    avoided = arm.solve(plain.q, target, max_iterations=300)
    assert plain.success and avoided.success
    margins = joint_limit_margins(plain.q, arm.lower, arm.upper)
    assert np.argmin(margins) == 0 and margins.min() < 0.05  # joint 1 by its limit
    after = joint_limit_margins(avoided.q, arm.lower, arm.upper)
    assert after[0] > 0.5 and after.min() > 0.3
    np.testing.assert_allclose(arm.task(avoided.q), target, atol=1e-7)  # the same rod pose
    np.testing.assert_allclose(avoided.q[[3]], plain.q[[3]], atol=1e-6)  # the elbow's angle is the task's
