# The 0.25 mm cell (diagrams/rod_insertion_tight.yaml: vision aligns in few looks, the insertion
# is force-guided under the 20 N limit, the 0.5 mm chamfer, 2 grey levels of image noise) on the
# 7-joint arm, from the first 200 of the tight campaign's draws (diagrams/campaigns/insertion_tight.yaml:
# the same seed and distributions). The variant sets on rod_insertion_7dof.yaml exactly the keys
# in which rod_insertion_tight.yaml differs from rod_insertion.yaml.
#   partial-servo campaign diagrams/campaigns/insertion_tight_7dof.yaml --workers 2 --out out/tight_7dof
scenario: ../rod_insertion_7dof.yaml
trials: 200
seed: 2112
distributions:
  task.p0: !Uniform {low: [-0.01, 0.04, -0.07, 0.0, -0.55], high: [0.07, 0.12, 0.01, 0.6, 0.05]}
  camera.theta0: !Uniform {low: -3.0, high: 3.0}
  calibration.r_error: !Uniform {low: -0.1, high: 0.1}
  calibration.f_error: !Uniform {low: -0.1, high: 0.1}
  calibration.base_to_table_error: !Uniform {low: -0.02, high: 0.02}
variants:
  chamfer: {task.bore_radius: 0.00525, task.bore_segments: 96, task.chamfer: 0.0005, task.goal_offset_px: 40.0,
            task.alignment.steps: 3, task.alignment.span: 0.6, task.insertion_control: force, camera.step: 0.3,
            controller.name: estimating, controller.lam_estimate: 1.0, policy.name: active,
            estimator.model: perspective, estimator.pixel_noise: 1.0, camera.image_noise: 2.0}
