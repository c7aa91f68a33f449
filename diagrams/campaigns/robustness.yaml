# Fewest looks when the truth is imperfect and the estimator is not told (issue 20): the
# estimating controller with the active camera against the paper's law (time sharing) on the
# same 100 randomised starts (paired), the 3-D rod task with a real (full-perspective) camera,
# the controller's r and f off by up to 15 %. The estimator keeps the settings of
# rod_3d_fewest_looks.yaml (it guesses 0.5 px and learns the rest). The sets:
#   px05 .. px5: image noise 0.5, 1, 2, 5 px;
#   move_error: each executed move off by a gain within +-5 % (per component, per run) plus
#     0.5 mm (and 0.5 mrad) of noise, at 0.5 px;
#   outliers: 5 % of the images with one endpoint 40 px off, at 0.5 px;
#   dropouts: 30 % of the images lost (attempted images count as looks), at 0.5 px.
# The information floor (the fewest looks any estimator could need) is in results.csv's `floor`
# column and report.json's variants.<name>.looks_over_floor.
#   partial-servo campaign diagrams/campaigns/robustness.yaml --out out/robustness
scenario: ../rod_3d_fewest_looks.yaml
trials: 100
seed: 2026
distributions:
  task.p0: !Uniform {low: [-0.08, -0.08, -0.08, -0.4, -0.4], high: [0.08, 0.08, 0.08, 0.4, 0.4]}
  camera.theta0: !Uniform {low: -1.0, high: 1.0}
  calibration.r_error: !Uniform {low: -0.15, high: 0.15}
  calibration.f_error: !Uniform {low: -0.15, high: 0.15}
  camera.pixel_noise: !Fixed {value: 0.5}
  camera.seed: !Seed {}
  stop.max_steps: !Fixed {value: 500}
variants:
  px05_estimating: {controller.name: estimating, policy.name: active, camera.pixel_noise: 0.5}
  px05_paper: {controller.name: jacobian, policy.name: time_sharing, camera.pixel_noise: 0.5}
  px1_estimating: {controller.name: estimating, policy.name: active, camera.pixel_noise: 1.0}
  px1_paper: {controller.name: jacobian, policy.name: time_sharing, camera.pixel_noise: 1.0}
  px2_estimating: {controller.name: estimating, policy.name: active, camera.pixel_noise: 2.0}
  px2_paper: {controller.name: jacobian, policy.name: time_sharing, camera.pixel_noise: 2.0}
  px5_estimating: {controller.name: estimating, policy.name: active, camera.pixel_noise: 5.0}
  px5_paper: {controller.name: jacobian, policy.name: time_sharing, camera.pixel_noise: 5.0}
  move_error_estimating: {controller.name: estimating, policy.name: active, robot.move_error: 0.05, robot.move_noise: 0.0005}
  move_error_paper: {controller.name: jacobian, policy.name: time_sharing, robot.move_error: 0.05, robot.move_noise: 0.0005}
  outliers_estimating: {controller.name: estimating, policy.name: active, camera.outlier_probability: 0.05, camera.outlier_px: 40.0}
  outliers_paper: {controller.name: jacobian, policy.name: time_sharing, camera.outlier_probability: 0.05, camera.outlier_px: 40.0}
  dropouts_estimating: {controller.name: estimating, policy.name: active, camera.dropout_probability: 0.3}
  dropouts_paper: {controller.name: jacobian, policy.name: time_sharing, camera.dropout_probability: 0.3}
