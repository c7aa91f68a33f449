import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DIAGRAMS = os.path.join(ROOT, "diagrams")
# The last columns of a campaign's results.csv, in their public order (docs: README, "Campaigns").
RESULTS_TABLE_TAIL = [
    "error",
    "floor",
    "max_wrist_force_n",
    "force_limit_exceeded",
    "joint_limit_failures",
    "min_joint_limit_margin_rad",
    "max_net_contact_force_n",
    "max_single_contact_force_n",
    "warnings",
]


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


# A small campaign of the point task: seeded draws of the gain, two variants.
POINT_CAMPAIGN = """scenario: {scenario}
trials: {trials}
seed: 7
distributions:
  controller.lam: !Uniform {{low: 0.2, high: 0.6}}
variants:
  a: {{}}
  b: {{policy.first_direction: -1.0}}
"""


def point_campaign_file(folder, trials):
    """The path of :data:`POINT_CAMPAIGN` with ``trials`` trials, written into ``folder``."""
    path = folder / "campaign.yaml"
    path.write_text(POINT_CAMPAIGN.format(scenario=scenario_path("point_2d.yaml"), trials=trials))
    return path


def scenario_path(name):
    return os.path.join(DIAGRAMS, name)


def pose_cell(built, context, q_arm, theta):
    """Put the robot cell of ``built`` (a cell BuiltDiagram, or the station's Cell handles) at arm
    joints ``q_arm`` (n,) and table angle ``theta`` in ``context`` (its root context); returns
    the plant's context."""
    cell = getattr(built, "cell", built)
    plant = cell.plant
    plant_context = plant.GetMyMutableContextFromRoot(context)
    q = plant.GetPositions(plant_context)
    q[cell.arm_position_indices()], q[cell.table_position_index()] = q_arm, theta
    plant.SetPositions(plant_context, q)
    return plant_context


def home(scenario):
    """(n,) the arm's home configuration of a cell scenario (``task.station.arm.home``)."""
    return np.array(scenario.task.station.arm.home, dtype=float)


def build_station_alone(scenario, q0=None):
    """(Cell handles, station Diagram, its context, the true kinematics on its plant, CellGeometry)
    of a cell scenario's station (:func:`partial_servo.cell.station.build_station`), the arm at
    ``q0`` (default: home)."""
    from partial_servo.cell.arm_kinematics import ArmKinematics
    from partial_servo.cell.station import build_station

    diagram, cell = build_station(scenario, home(scenario) if q0 is None else q0)
    context = diagram.CreateDefaultContext()
    return cell, diagram, context, ArmKinematics(cell.plant, cell.models, cell.params.p_WT), cell.params


def analytic_uv(X_WC, p_W, params):
    """(u, v) [px]: the cell camera's pinhole projection of p_W (3,) from pose X_WC
    (RigidTransform), with the cell's focal length and principal point (``params``: CellGeometry)."""
    from partial_servo.cell.model import principal_point
    from partial_servo.maths.frames import points_in_camera_frame

    x, y, z = points_in_camera_frame(np.array([p_W]), X_WC.GetAsMatrix34().reshape(-1))[0]
    cx, cy = principal_point(params)
    return np.array([params.f * x / z + cx, params.f * y / z + cy])
