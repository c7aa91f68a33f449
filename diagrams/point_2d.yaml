# The reduced 2-D task of paper sec. 4.1 (Figs. 4-5): a point on a plane, one camera on a
# circle about the goal, weak perspective, the paper's camera-moving policy.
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
  lam: 0.3              # gain lambda, in (0, 2); 0.2-0.4 is best (paper Fig. 4)
  rank_tolerance: 1.0e-9
calibration:            # the controller believes r (1 + r_error), f (1 + f_error)
  r_error: 0.0
  f_error: 0.0
policy:
  name: paper           # paper | time_sharing | fixed_rotation | static
  first_direction: 1.0  # the first camera step's direction (the paper: arbitrary)
stop:
  eps: 0.01             # converged when |P| < eps [m]
  max_steps: 2000
