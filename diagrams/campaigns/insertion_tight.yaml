# Issue 21's certificate: the robot cell at 0.25 mm radial clearance (diagrams/rod_insertion_tight.yaml:
# vision aligns in few looks, the insertion is force-guided under the 20 N limit) from 1,000
# random starts, with the 0.5 mm chamfer and without. The draws: the start p0 within +-4 cm and
# its slopes within +-0.3 of the default, the camera anywhere in +-3 rad, r and f off by up to
# 10 %, the base by up to 2 cm; 2 grey levels of image noise on the rendered colour image (the
# measurement's input). Today's vision-only push on the same draws:
# diagrams/campaigns/insertion_tight_vision.yaml (100 trials).
#   partial-servo campaign diagrams/campaigns/insertion_tight.yaml --workers 2 --out out/tight
scenario: ../rod_insertion_tight.yaml
trials: 1000
seed: 2112
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.55], high: [0.07, 0.12, 0.01, 0.6, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}
variants:
  chamfer: {task.chamfer: 0.0005, camera.image_noise: 2.0}
  no_chamfer: {task.chamfer: 0.0, camera.image_noise: 2.0}
