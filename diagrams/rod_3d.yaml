# The 3-D rod task of paper sec. 4.2 with an ideal (kinematic) robot: align a rod with a pipe,
# fed back by one camera on a turntable; weak-perspective controller, time-sharing camera.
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
  measurement: weak            # weak | perspective
  pixel_noise: 0.0
  seed: 0
  axis_offset: [0.0, 0.0]
  period: 1.0
controller:
  lam: 0.3
  rank_tolerance: 1.0e-9
calibration:
  r_error: 0.0
  f_error: 0.0
policy:
  name: time_sharing
  first_direction: 1.0
  switch_period: 10            # the target alternates every 10 steps (paper sec. 4.2.3)
  first_subtask: endpoint      # endpoint | slope
stop:
  eps: 0.001                   # converged: |(X, Y, Z)| < 1 mm ...
  angle_tolerance_deg: 1.0     # ... and rod-pipe angle < 1 degree
  max_steps: 2000
