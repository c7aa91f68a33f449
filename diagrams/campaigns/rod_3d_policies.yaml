# Every camera policy of the paper against the estimating controller with the active camera, on
# the same 1,000 randomised starts (paired): the 3-D rod task with a real (full-perspective)
# camera, the controller's r and f off by up to 15 %, 0.5 px image noise.
#   partial-servo campaign diagrams/campaigns/rod_3d_policies.yaml --out out/campaign
scenario: ../rod_3d_fewest_looks.yaml
trials: 1000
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
  paper: {controller.name: jacobian, policy.name: paper}
  time_sharing: {controller.name: jacobian, policy.name: time_sharing}
  fixed_rotation: {controller.name: jacobian, policy.name: fixed_rotation}
  estimating_active: {controller.name: estimating, policy.name: active}
