# The arm's joint limits: the 2 mm cell (rod_insertion.yaml) from the insertion campaign's starts
# (diagrams/campaigns/insertion.yaml's draws, a wider slope range), each run with and without the
# joint-limit avoidance (task.joint_limits.avoid), for the straight tool (the rod along joint 6's
# axis: its spare freedom is joint 6 alone) and a tool tilted 0.5 rad to the flange's axis (its
# spin moves joint 5 too). results.csv has joint_limit_failures and min_joint_limit_margin_rad
# per run; docs/ROBOT_CELL.md ("Joint limits and the arm's spare freedom") reads them.
#   partial-servo campaign diagrams/campaigns/joint_limits.yaml --workers 2 --out out/joint_limits
scenario: ../rod_insertion.yaml
trials: 150
seed: 2212
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.7], high: [0.07, 0.12, 0.01, 0.75, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}
variants:
  straight: {task.tool_tilt: 0.0, task.joint_limits.avoid: false}
  straight_avoid: {task.tool_tilt: 0.0, task.joint_limits.avoid: true}
  tilted: {task.tool_tilt: 0.5, task.joint_limits.avoid: false}
  tilted_avoid: {task.tool_tilt: 0.5, task.joint_limits.avoid: true}
