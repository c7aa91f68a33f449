# A stereo pair whose cameras are occluded in turn (paper secs. 1 and 3): two fixed cameras on
# the 0.35 m circle; each step each camera sees the rods or not; the same generic Jacobian
# controller moves on the rows of the cameras that see them.
task: !StereoRods
  p0: [0.05, 0.10, -0.06, 0.3, -0.2]   # (X, Y, Z [m], alpha - alpha_d, beta - beta_d)
  alpha_d: 0.2
  beta_d: -0.1
  rod_length: 0.1
  pipe_length: 0.1
  camera_angles: [0.0, 1.2]            # theta of each camera [rad]
  occlusion:
    probability: 0.5                   # each camera occluded independently, per step
    pattern: []                        # e.g. [[1, 0], [0, 1]]: cycled rows of 0/1; overrides probability
    seed: 0
camera:
  r: 0.35
  f: 600.0
  measurement: weak                    # weak | perspective
  pixel_noise: 0.0
  seed: 0
  period: 1.0
controller:
  lam: 0.5
  rank_tolerance: 1.0e-9
calibration:
  r_error: 0.0
  f_error: 0.0
stop:
  eps: 0.001
  angle_tolerance_deg: 1.0
  max_steps: 500
