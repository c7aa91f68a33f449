# The arm's joint limits on the 7-joint arm (diagrams/rod_insertion_7dof.yaml), from the joint-limit
# campaign's draws (diagrams/campaigns/joint_limits.yaml: the same seed and distributions, its
# wider slope range), each run with and without the joint-limit avoidance (task.joint_limits.avoid),
# which acts in the 5-D rod task's two-dimensional null space: the rod's spin (joint 7) and the
# elbow's self-motion. Two placements: the arm facing the pipe (the shipped cell), and the arm's
# base turned by 2.95 rad (task.base_yaw), as when the arm also serves a station behind it: joint 1
# then reaches the pipe 0.07 rad inside its limit, a limit the elbow's self-motion can relieve
# (joints 1, 3 and 5 trade against each other; the pitch joints 2, 4 and 6 it cannot: the planar
# elbow-up posture is their minimiser, docs/ROBOT_CELL.md). results.csv has joint_limit_failures
# and min_joint_limit_margin_rad per run.
#   partial-servo campaign diagrams/campaigns/joint_limits_7dof.yaml --workers 2 --out out/joint_limits_7dof
scenario: ../rod_insertion_7dof.yaml
trials: 150
seed: 2212
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.7], high: [0.07, 0.12, 0.01, 0.75, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}
variants:
  facing: {task.joint_limits.avoid: false}
  facing_avoid: {task.joint_limits.avoid: true}
  turned: {task.base_yaw: 2.95, task.station.arm.home: [-2.893, 0.858, 0.0, 1.722, 0.0, 0.562, 0.0],
           task.joint_limits.avoid: false}
  turned_avoid: {task.base_yaw: 2.95, task.station.arm.home: [-2.893, 0.858, 0.0, 1.722, 0.0, 0.562, 0.0],
                 task.joint_limits.avoid: true}
