# Today's vision-only push (task.insertion_control: vision) on the first 100 draws of
# diagrams/campaigns/insertion_tight.yaml (the same seed and distributions): the comparison for the
# force-guided insertion at 0.25 mm radial clearance.
#   partial-servo campaign diagrams/campaigns/insertion_tight_vision.yaml --workers 2 --out out/tight_vision
scenario: ../rod_insertion_tight.yaml
trials: 100
seed: 2112
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.55], high: [0.07, 0.12, 0.01, 0.6, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}

variants:
  vision_chamfer: {task.chamfer: 0.0005, task.insertion_control: vision, camera.image_noise: 2.0}
  vision_no_chamfer: {task.chamfer: 0.0, task.insertion_control: vision, camera.image_noise: 2.0}
