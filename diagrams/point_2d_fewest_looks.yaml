# Fewest looks: the reduced 2-D task of point_2d.yaml (same task, tolerance and camera step
# limit), moved by the multi-view estimate once it is confident (the paper's law before that) and
# turned to the most informative next view. --set controller.name=jacobian and
# --set policy.name=paper give back the paper's loop.
task: !PointTask
  p0: [7.0, 7.0]        # initial position (X, Z) of the point [m] (paper: wP_1 = (7, 7))
camera:
  theta0: 0.0           # initial camera angle [rad]
  step: 0.2             # constant camera step [rad]
  r: 20.0               # camera radius [m]
  f: 800.0              # focal length [px]
  measurement: weak     # the true camera: weak | perspective
  pixel_noise: 0.0      # Gaussian image noise, std [px]
  seed: 0
  axis_offset: [0.0, 0.0]  # turntable axis (x, z) relative to the goal [m]
  period: 1.0           # one look-and-move step [s]
controller:
  name: estimating      # jacobian (the paper's) | estimating (the multi-view estimate)
  lam_estimate: 1.0     # dP = -lam_estimate P_hat once the estimate is confident
  lam: 0.3              # gain lambda, in (0, 2); 0.2-0.4 is best (paper Fig. 4)
  rank_tolerance: 1.0e-9
calibration:            # the controller believes r (1 + r_error), f (1 + f_error)
  r_error: 0.0
  f_error: 0.0
policy:
  name: active          # active | paper | time_sharing | fixed_rotation | static
  first_direction: 1.0  # the first camera step's direction (the paper: arbitrary)
estimator:
  model: weak           # the paper's 2-D task is weak perspective
  pixel_noise: 0.5      # [px]
  prior_position_std: 10.0  # [m]
  calibration_std: 0.2
  move_noise: 0.02
  move_noise_abs: 1.0e-4
  gate_probability: 0.999
  confident_std: 10.0   # in stop tolerances
  iterations: 5
stop:
  eps: 0.01             # converged when |P| < eps [m]
  max_steps: 2000
