"""Issue 21: the wrist's force-torque sensor and the force-guided insertion at 0.25 mm clearance.

The rule (cell.compliance.compliance_step) on constructed inputs; the sensor's algebra on a
known wrench; the sensor in the plant against the simulation's own contact force; the tight
cell inserting from a start whose rod lands on the pipe's face (no chamfer) under the force
limit; the vision push at the same start; the scenario's refusals."""

import numpy as np
import pytest

from conftest import scenario_path
from partial_servo.cell.compliance import (
    APPROACH,
    BACKOFF,
    CAUGHT_SLIDE,
    CONTACT,
    GAVE_UP,
    IDLE,
    across_axis,
    centre_of_pressure,
    commanded_offset,
    compliance_step,
    initial_state,
    slope_rates,
    started_state,
)
from partial_servo.cell.force_sensing import GRAVITY_W, contact_wrench
from partial_servo.pipeline import run
from partial_servo.scenario import ScenarioError, load_scenario

TIGHT = scenario_path("rod_insertion_tight.yaml")
PARAMS = load_scenario(TIGHT).task.compliance
AXIS = np.array([0.0, 1.0, 0.0])
E1, E2 = across_axis(AXIS)
GEOMETRY = (AXIS, E1, E2, 0.03, 0.02)  # expected contact 30 mm, depth 20 mm
DT = 0.02
NO_FORCE = np.zeros(3)


def step(x, force=NO_FORCE, moment=NO_FORCE, progress=0.0, max_force=20.0, lateral=(0.0, 0.0)):
    return compliance_step(x, force, moment, progress, GEOMETRY, PARAMS, max_force, DT, lateral)


def touching():
    """A state just after the first contact, 30 mm down."""
    x = started_state()
    x.travel = 0.03
    x = step(x, force=3.0 * AXIS, progress=0.03)
    assert x.phase == CONTACT
    return x


def test_the_sensor_algebra_removes_the_weight_and_moves_the_moment_to_the_rods_end():
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R_WR = q * np.sign(np.linalg.det(q))
    mass, com_R, tip_R = 0.02, np.array([0.08, 0.0, 0.0]), np.array([0.13, 0.0, 0.0])
    # A contact force F_W at the point p_R on the rod, in equilibrium with the weld's reaction.
    F_W, p_R = np.array([1.0, -2.0, 4.0]), np.array([0.12, 0.004, -0.002])
    weight_R = R_WR.T @ (mass * GRAVITY_W)
    F_R = R_WR.T @ F_W
    force = -(F_R + weight_R)  # the flange's force on the rod, about R's origin, in R
    moment = -(np.cross(p_R, F_R) + np.cross(com_R, weight_R))
    wrench = contact_wrench(np.concatenate([moment, force]), R_WR, mass, com_R, tip_R)
    np.testing.assert_allclose(wrench[3:], F_W, atol=1e-12)
    np.testing.assert_allclose(wrench[:3], R_WR @ np.cross(p_R - tip_R, F_R), atol=1e-12)
    # At rest and untouched the reading is the weight only: no contact.
    rest = np.concatenate([-np.cross(com_R, weight_R), -weight_R])
    np.testing.assert_allclose(contact_wrench(rest, R_WR, mass, com_R, tip_R), np.zeros(6), atol=1e-12)


def test_the_approach_slows_near_the_pipe_and_stops_at_contact():
    x = started_state()
    x = step(x)
    assert x.phase == APPROACH and x.travel == pytest.approx(PARAMS.approach_speed * DT)
    x.travel = 0.03 - PARAMS.slow_margin
    before = x.travel
    x = step(x)
    assert x.travel - before == pytest.approx(PARAMS.slow_speed * DT)
    x = step(x, force=np.array([0.0, 0.5 * PARAMS.contact_force_n, 0.0]))
    assert x.phase == APPROACH  # below the contact force: no contact
    x = step(x, force=np.array([0.0, 1.2 * PARAMS.contact_force_n, 0.0]), progress=0.029)
    assert x.phase == CONTACT and x.contact_progress == 0.029 and x.contact_travel == x.travel


def test_an_approach_that_never_touches_gives_up_well_past_the_expected_face():
    x = started_state()
    x.travel = 1.5 * 0.03 + 0.02 + 0.01 - 0.001
    x = step(x)
    assert x.phase == APPROACH
    x.travel += 0.002
    assert step(x).phase == GAVE_UP


def test_in_contact_the_axial_force_is_regulated_and_the_command_yields_laterally():
    x = touching()
    light = step(x, force=0.5 * PARAMS.search_force_n * AXIS, progress=0.03)
    hard = step(x, force=2.0 * PARAMS.search_force_n * AXIS, progress=0.03)
    assert light.travel > x.travel > hard.travel  # presses on when light, eases off when hard
    pushed = step(x, force=PARAMS.search_force_n * AXIS + 2.0 * E1, progress=0.03)
    assert pushed.l1 == pytest.approx(x.l1 + PARAMS.lateral_admittance * 2.0 * DT)  # towards the push


def rim_wrench(offset_e1, force=None):
    """The wrench of a rod resting on the rim: an axial force f a at the far side of its 5 mm
    disc from the bore, which lies ``offset_e1`` (sign) along e1 from the rod's end."""
    f = PARAMS.search_force_n if force is None else force
    r = -np.sign(offset_e1) * 0.005 * E1  # the support crescent, away from the bore
    return f * AXIS, np.cross(r, f * AXIS)


def test_the_centre_of_pressure_is_where_the_force_acts_across_the_axis():
    r = 0.004 * E1 - 0.002 * E2
    force = 3.0 * AXIS
    np.testing.assert_allclose(centre_of_pressure(force, np.cross(r, force), AXIS), r, atol=1e-15)
    assert centre_of_pressure(-force, np.cross(r, -force), AXIS) is None  # pulled, not pressed


def test_the_search_slides_towards_the_bore_after_the_dwell_and_slows_once_caught():
    x = touching()
    force, moment = rim_wrench(-1.0)  # the bore is along -e1
    for _ in range(int(np.ceil(PARAMS.dwell / DT)) - 1):
        x = step(x, force=force, moment=moment, progress=0.03)
    assert x.s1 == 0.0 and x.s2 == 0.0
    x = step(x, force=force, moment=moment, progress=0.03)
    x = step(x, force=force, moment=moment, progress=0.03)
    assert x.s1 < 0.0 and x.s2 == pytest.approx(0.0)
    before = x.s1
    moved = step(x, force=force, moment=moment, progress=0.03)
    assert before - moved.s1 == pytest.approx(PARAMS.search_speed * DT)
    # Caught on the bore's edge: the command's lateral part goes to where the rod's end is, once.
    caught = step(x, force=force, moment=moment, progress=0.03 + 2.0 * PARAMS.catch_drop, lateral=(-0.001, 0.0))
    assert caught.caught and not caught.in_bore
    assert caught.l1 + caught.s1 == pytest.approx(-0.001 - CAUGHT_SLIDE * PARAMS.search_speed * DT)
    slower = step(caught, force=force, moment=moment, progress=0.03 + 2.0 * PARAMS.catch_drop, lateral=(0.0, 0.0))
    assert caught.s1 - slower.s1 == pytest.approx(CAUGHT_SLIDE * PARAMS.search_speed * DT)
    offset = commanded_offset(slower, AXIS, E1, E2)
    assert offset[0] == pytest.approx(slower.l1 + slower.s1) and offset[2] == pytest.approx(slower.l2 + slower.s2)
    x.s1 = -1.01 * PARAMS.search_radius - x.l1
    assert step(x, force=force, moment=moment, progress=0.03).phase == GAVE_UP


def test_the_insertion_gives_up_some_time_after_the_first_touch():
    x = touching()
    x.contact_time = PARAMS.give_up_time
    assert step(x, force=PARAMS.search_force_n * AXIS, progress=0.03).phase == GAVE_UP


def test_in_the_bore_the_command_turns_towards_the_mouths_push_about_the_rods_end_within_max_tilt():
    x = touching()
    x = step(x, force=PARAMS.search_force_n * AXIS, progress=0.03 + PARAMS.entry_drop)
    assert x.in_bore
    # The mouth pushes the rod's side 10 mm above its end in +x: M = (0.01 a) x F.
    moment = np.cross(0.01 * AXIS, np.array([3.0, 0.0, 0.0]))
    turned = step(x, force=np.array([3.0, PARAMS.target_force_n, 0.0]), moment=moment, progress=0.04)
    assert turned.d_alpha > 0.0 and turned.d_beta == pytest.approx(0.0)
    np.testing.assert_allclose(slope_rates(np.array([0.0, 0.0, -1.0]), AXIS), (1.0, 0.0))
    for _ in range(10000):
        turned = step(turned, moment=100.0 * moment, progress=0.04)
    assert turned.d_alpha == pytest.approx(PARAMS.max_tilt)
    # The command's offset keeps the rod's end where it was (the turn is about it).
    offset = commanded_offset(turned, AXIS, E1, E2)
    assert offset[3] == pytest.approx(PARAMS.max_tilt) and offset[1] == pytest.approx(-turned.travel)


def test_above_the_back_off_level_the_arm_retracts_and_gives_up_after_max_backoffs():
    x = touching()
    level = PARAMS.backoff_fraction * 20.0
    backing = step(x, force=1.01 * level * AXIS, progress=0.03)
    assert backing.phase == BACKOFF and backing.backoffs == 1
    assert backing.backoff_to == pytest.approx(x.travel - PARAMS.backoff_distance)
    while backing.phase == BACKOFF:
        before = backing.travel
        backing = step(backing, progress=0.03)
        assert backing.travel < before
    assert backing.phase == CONTACT and backing.travel == pytest.approx(x.travel - PARAMS.backoff_distance)
    backing.backoffs = PARAMS.max_backoffs
    assert step(backing, force=1.01 * level * AXIS, progress=0.03).phase == GAVE_UP


def test_an_idle_rule_does_nothing():
    x = step(initial_state(), force=100.0 * AXIS)
    assert x.phase == IDLE and x.travel == 0.0 and not commanded_offset(x, AXIS, E1, E2).any()


@pytest.fixture(scope="module")
def rim_start():
    """The rod lands on the face of the chamfer-free pipe about 1.3 mm off its axis, by
    construction: it starts 4 mm above the pipe's top, 0.8 mm off along the camera's optical
    axis (theta0 = 0: Z, which one view cannot see) and the insertion starts at the first
    image (the paper's loop with a one-image alignment), so vision removes nothing of it."""
    return [
        "camera.cell_image=label",
        "task.chamfer=0",
        "controller.name=jacobian",
        "policy.name=time_sharing",
        "task.p0=[0.0,0.004,0.0008,0.0,0.0]",
        "task.goal_offset_px=6",  # the hover's expected height: 4 mm
        "task.alignment.steps=1",
        "task.alignment.span=0",
        "task.alignment.px=100",
        "task.alignment.slope=1",
    ]


def test_the_force_guided_insertion_searches_the_face_and_inserts_under_the_limit(rim_start):
    record = run(load_scenario(TIGHT, rim_start))
    summary = record.summary
    assert summary["inserted"] and not summary["jammed"] and not summary["force_limit_exceeded"]
    assert summary["max_wrist_force_n"] < PARAMS.backoff_fraction * 20.0
    assert record.step.size <= 20  # looks to the full depth
    trace = record.built.extras["wrist_trace"]
    assert CONTACT in trace["phase"]  # it touched, and searched
    # The sensor reads the simulation's contact force while the rod rests on the face (one
    # contact region, no squeeze): the two agree.
    sensed = np.linalg.norm(trace["force"], axis=1)
    resting = (trace["phase"] == CONTACT) & (trace["contact"] > 1.0)
    assert resting.sum() > 10
    np.testing.assert_allclose(np.median(sensed[resting] / trace["contact"][resting]), 1.0, atol=0.05)
    for column in ("wrist_force_n", "wrist_torque_nm", "compliance_phase"):
        assert record.extra[column].shape == (record.step.size,)
    assert np.max(record.extra["wrist_force_n"]) == pytest.approx(summary["max_wrist_force_n"])


def test_the_vision_push_at_the_same_start_stays_selectable_and_jams_on_the_face(rim_start):
    record = run(load_scenario(TIGHT, [*rim_start, "task.insertion_control=vision"]))
    summary = record.summary
    assert not summary["inserted"] and summary["jammed"]
    assert summary["insertion_control"] == "vision" and "compliance_phase" not in record.extra


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("task.insertion_control=push", "insertion_control"),
        ("task.max_force_n=0", "max_force_n"),
        ("task.compliance.period=0.03", "whole multiple"),
        ("task.compliance.target_force_n=16", "backoff_fraction"),
        ("task.compliance.contact_force_n=3", "contact_force_n"),
        ("task.compliance.max_tilt=0.5", "max_tilt"),
        ("task.compliance.max_backoffs=-1", "max_backoffs"),
        ("task.compliance.search_speed=nan", "search_speed"),
        ("task.compliance.give_up_time=0", "give_up_time"),
    ],
)
def test_bad_force_settings_are_refused(override, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(TIGHT, [override])


def test_meshcat_shows_the_wrists_force_as_an_arrow(rim_start):
    from partial_servo.cell.force_sensing import ARROW_PATH, ARROW_SCALE, WristForceArrow
    from partial_servo.report.meshcat import make_meshcat

    meshcat = make_meshcat("localhost")
    record = run(load_scenario(TIGHT, rim_start), meshcat=meshcat)
    assert any(isinstance(system, WristForceArrow) for system in record.built.diagram.GetSystems())
    path = f"/drake/{ARROW_PATH}"
    assert meshcat.HasPath(path) and meshcat._GetPackedProperty(path, "scale")  # it was drawn, scaled
    # The arrow's pose for a known force: from the rod's end along the force, ARROW_SCALE m per N.
    arrow = next(s for s in record.built.diagram.GetSystems() if isinstance(s, WristForceArrow))
    X, length = arrow.arrow_pose(np.array([0.0, 0.0, 10.0]), np.array([0.1, 0.2, 0.3]))
    assert length == pytest.approx(10.0 * ARROW_SCALE)
    np.testing.assert_allclose(X.translation(), [0.1, 0.2, 0.3 + 0.5 * length])
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [0.0, 0.0, 1.0], atol=1e-12)


class _Info:
    """A stand-in of Drake's PointPairContactInfo: the force on body B, in W."""

    def __init__(self, a, b, force):
        self.a, self.b, self.force = a, b, np.asarray(force, dtype=float)

    def bodyA_index(self):
        return self.a

    def bodyB_index(self):
        return self.b

    def contact_force(self):
        return self.force


class _Results:
    def __init__(self, infos):
        self.infos = infos

    def num_point_pair_contacts(self):
        return len(self.infos)

    def point_pair_contact_info(self, i):
        return self.infos[i]

    def num_hydroelastic_contacts(self):
        return 0


def test_the_contact_forces_on_the_robot_are_a_sum_a_net_force_and_a_largest_one():
    """Issue 35: max_contact_force_n was a sum of magnitudes only. Two pieces of the bore push
    the rod (body 1, the robot's) from opposite sides and one from below; a contact within the
    robot (1 on 2) counts in neither the net force nor against the world."""
    from partial_servo.cell.force_sensing import robot_contact_forces

    results = _Results(
        [
            _Info(0, 1, [3.0, 0.0, 0.0]),  # the world's piece (A) on the rod (B): +f
            _Info(1, 0, [3.0, 0.0, 0.0]),  # the rod as A: the force on it is -f
            _Info(0, 1, [0.0, 0.0, 4.0]),
            _Info(1, 2, [0.0, 9.0, 0.0]),  # the robot on itself
            _Info(0, 5, [7.0, 7.0, 7.0]),  # not the robot's
        ]
    )
    total, net, largest = robot_contact_forces(results, {1, 2}, set())
    assert total == pytest.approx(3.0 + 3.0 + 4.0 + 9.0)
    np.testing.assert_allclose(net, [0.0, 0.0, 4.0])
    assert largest == pytest.approx(9.0)


def test_a_chamfered_insertion_reports_the_net_force_the_wrist_senses_and_the_largest_contact():
    """The sum of magnitudes of a touch of the chamfer's overlapping pieces is several times any
    force; the net contact force agrees with the wrist's reading within its inertia error, and
    the largest single contact is below both (campaign trial 0 of insertion_tight.yaml)."""
    from partial_servo.campaign import load_campaign
    from partial_servo.scenario import variant

    campaign = load_campaign(scenario_path("campaigns/insertion_tight.yaml"))
    scenario = variant(load_scenario(TIGHT), campaign.overrides(0, "chamfer"))
    record = run(scenario)
    summary = record.summary
    assert summary["inserted"] and summary["contact_steps"] > 0
    net, wrist, total = summary["max_net_contact_force_n"], summary["max_wrist_force_n"], summary["max_contact_force_n"]
    assert total > 3.0 * net > 0.0  # the sum counts each touching piece
    assert abs(wrist - net) < 0.1 * net and summary["max_wrist_net_difference_n"] < 0.5
    assert 0.0 < summary["max_single_contact_force_n"] < net
    for column in ("net_contact_force_n", "largest_contact_force_n"):
        assert record.extra[column].shape == (record.step.size,)
    assert np.max(record.extra["net_contact_force_n"]) == pytest.approx(net)
