# Fewest looks: the 3-D rod task of rod_3d.yaml (same task, tolerances and camera step limit)
# with a real, full-perspective camera, moved by the multi-view estimate once it is confident
# (the paper's law before that) and turned to the most informative next view. The paper's
# controller and policies stay selectable: --set controller.name=jacobian,
# --set policy.name=time_sharing.
task: !RodTask
  p0: [0.05, 0.10, -0.06, 0.3, -0.2]  # (X, Y, Z [m], alpha - alpha_d, beta - beta_d)
  alpha_d: 0.2                 # the pipe's direction (alpha_d, 1, beta_d): tilted
  beta_d: -0.1
  rod_length: 0.1              # [m]
  pipe_length: 0.1             # [m]
camera:
  theta0: 0.0
  step: 0.2                    # constant camera step [rad] (paper sec. 5: 0.2 rad)
  r: 0.35                      # camera radius [m] (paper sec. 5: about 350 mm)
  f: 600.0                     # focal length [px]
  measurement: perspective     # weak | perspective (the true camera)
  pixel_noise: 0.0
  seed: 0
  axis_offset: [0.0, 0.0]
  period: 1.0
controller:
  name: estimating             # jacobian (the paper's) | estimating (the multi-view estimate)
  lam: 0.3                     # the paper's law, used until the estimate is confident
  lam_estimate: 1.0            # dP = -lam_estimate P_hat once it is
  rank_tolerance: 1.0e-9
calibration:
  r_error: 0.0
  f_error: 0.0
policy:
  name: active                 # the most informative next view | paper | time_sharing | ...
  first_direction: 1.0
  switch_period: 10            # the target alternates every 10 steps (paper sec. 4.2.3)
  first_subtask: endpoint      # endpoint | slope
estimator:                     # the multi-view estimator (partial_servo.maths.estimating)
  model: perspective           # its measurement model
  pixel_noise: 0.5             # the image noise it assumes [px]
  prior_position_std: 0.1      # [m]
  prior_slope_std: 0.5
  calibration_std: 0.2         # prior on the relative errors of r and f
  move_noise: 0.02             # a move dP is made to within 2 % ...
  move_noise_abs: 3.0e-4       # ... plus 0.3 mm (a hedge: 0.1 mm made moves off by 0.5 mm look like image noise)
  gate_probability: 0.999      # chi^2 innovation test
  confident_std: 10.0          # move on the estimate once every direction is known to 10 tolerances
  iterations: 5
stop:
  eps: 0.001                   # converged: |(X, Y, Z)| < 1 mm ...
  angle_tolerance_deg: 1.0     # ... and rod-pipe angle < 1 degree
  max_steps: 2000
