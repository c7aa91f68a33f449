"""Frames: paper eq. 11, Drake's camera frame, the 12-vector pose encoding."""

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from partial_servo.maths.frames import (
    R_WT,
    camera_pose_in_task_frame,
    camera_pose_in_world,
    drake_camera_to_paper,
    paper_camera_axes_T,
    points_in_camera_frame,
    pose_to_vector,
    task_to_world,
    vector_to_pose,
)


def test_world_rotation_is_proper_and_up_is_task_y():
    np.testing.assert_allclose(R_WT @ R_WT.T, np.eye(3))
    assert np.isclose(np.linalg.det(R_WT), 1.0)
    np.testing.assert_allclose(R_WT @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])


@pytest.mark.parametrize("theta", [0.0, 0.3, -1.2, 2.5])
def test_paper_coordinates_follow_seed_eq_11(theta, rng):
    r = 0.35
    X_WC = camera_pose_in_world(theta, r)
    p_T = rng.normal(size=(6, 3)) * 0.1
    c_P = drake_camera_to_paper(points_in_camera_frame(task_to_world(p_T), X_WC))
    X, Y, Z = p_T.T
    expected = np.stack([X * np.cos(theta) + Z * np.sin(theta), Y, -X * np.sin(theta) + Z * np.cos(theta) + r], axis=-1)
    np.testing.assert_allclose(c_P, expected, atol=1e-14)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.0])
def test_drake_camera_frame_is_proper_looks_at_axis_and_y_points_down(theta):
    R_TC, p_TC = camera_pose_in_task_frame(theta, 0.5, axis_offset=(0.1, -0.05))
    np.testing.assert_allclose(R_TC.T @ R_TC, np.eye(3), atol=1e-15)
    assert np.isclose(np.linalg.det(R_TC), 1.0)
    to_axis = np.array([0.1, 0.0, -0.05]) - p_TC
    np.testing.assert_allclose(R_TC[:, 2], to_axis / np.linalg.norm(to_axis), atol=1e-15)
    np.testing.assert_allclose(R_TC[:, 1], [0.0, -1.0, 0.0], atol=1e-15)  # +y_C down
    assert np.isclose(np.linalg.norm(to_axis), 0.5)


def test_paper_axes_are_right_handed_rows():
    axes = paper_camera_axes_T(0.4)
    np.testing.assert_allclose(np.cross(axes[0], axes[1]), axes[2], atol=1e-15)


def test_pose_vector_matches_drake_matrix34_and_round_trips(rng):
    R = RotationMatrix.MakeXRotation(0.3) @ RotationMatrix.MakeZRotation(-1.1)
    X = RigidTransform(R, rng.normal(size=3))
    vector = pose_to_vector(X.rotation().matrix(), X.translation())
    np.testing.assert_allclose(vector, X.GetAsMatrix34().reshape(-1))
    R_back, p_back = vector_to_pose(vector)
    np.testing.assert_allclose(R_back, X.rotation().matrix())
    np.testing.assert_allclose(p_back, X.translation())


def test_batched_camera_pose_equals_single():
    thetas = np.array([0.1, 0.5, -0.9])
    batch = camera_pose_in_world(thetas, 0.35, (0.01, 0.02), (0.0, 0.0, 0.5))
    for theta, row in zip(thetas, batch):
        np.testing.assert_allclose(row, camera_pose_in_world(theta, 0.35, (0.01, 0.02), (0.0, 0.0, 0.5)))
