# The insertion campaign's draws (diagrams/campaigns/insertion.yaml: the same seed, distributions
# and variants) on the 7-joint arm (diagrams/rod_insertion_7dof.yaml): the paper's loop against
# the fewest-looks loop, 100 randomised starts with rough calibration, the 2 mm cell.
#   partial-servo campaign diagrams/campaigns/insertion_7dof.yaml --workers 2 --out out/cells_7dof
scenario: ../rod_insertion_7dof.yaml
trials: 100
seed: 2026
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.55], high: [0.07, 0.12, 0.01, 0.6, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}
variants:
  seed: {}
  fewest_looks: {controller.name: estimating, controller.lam_estimate: 1.0, policy.name: active,
                 estimator.model: perspective, estimator.pixel_noise: 1.0, camera.step: 0.3,
                 task.goal_offset_px: 40.0, task.alignment.steps: 3, task.alignment.span: 0.6}
